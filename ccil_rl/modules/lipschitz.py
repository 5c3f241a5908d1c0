"""Lipschitz figures of MLPs: exact network bounds, spectral-norm projection, local Jacobian norms.

All estimates of ``‖J‖₂`` at data points use power iteration with Jacobian-vector products, never a full
Jacobian. For an MLP of Linear layers and elementwise activations, :func:`linearize_mlp` builds those products
from one forward pass (the layers' weights and the activations' slopes), which costs a fraction of
``torch.func.jvp`` / ``vjp``; any other function goes through ``torch.func``.
"""
from __future__ import annotations

from typing import Callable

import torch
from torch import nn
from torch.func import jvp, vjp


_SLOPES: dict[type, Callable[[torch.Tensor], torch.Tensor]] = {
    nn.ReLU: lambda h: (h > 0).to(h.dtype),
    nn.Tanh: lambda h: 1 - torch.tanh(h).square(),
    nn.ELU: lambda h: torch.where(h > 0, torch.ones_like(h), torch.exp(h)),  # alpha = 1
}

JacobianProducts = tuple[Callable[[torch.Tensor], torch.Tensor], Callable[[torch.Tensor], torch.Tensor]]


def linearize_mlp(net: nn.Module, x: torch.Tensor) -> tuple[torch.Tensor, JacobianProducts]:
    """``net(x)`` and the maps ``v ↦ J v`` and ``u ↦ Jᵀ u`` of its Jacobian at every row of ``x``.

    ``net`` must be a sequence of ``nn.Linear`` and ReLU / Tanh / ELU(1) modules (torchrl's ``MLP``);
    anything else raises ``TypeError``. The products keep the autograd graph of the weights (and of the
    slopes for smooth activations), so ``‖J v‖`` can be penalised.
    """
    layers = list(net) if isinstance(net, nn.Sequential) else [net]
    steps: list[tuple[str, torch.Tensor]] = []
    h = x
    for layer in layers:
        if isinstance(layer, nn.Linear):
            steps.append(("linear", layer.weight))
        elif type(layer) in _SLOPES and (not isinstance(layer, nn.ELU) or layer.alpha == 1.0):
            steps.append(("slope", _SLOPES[type(layer)](h)))
        else:
            raise TypeError(f"linearize_mlp: unsupported layer {type(layer).__name__}")
        h = layer(h)

    def jvp_fn(v: torch.Tensor) -> torch.Tensor:
        for kind, value in steps:
            v = v @ value.T if kind == "linear" else v * value
        return v

    def vjp_fn(u: torch.Tensor) -> torch.Tensor:
        for kind, value in reversed(steps):
            u = u @ value if kind == "linear" else u * value
        return u

    return h, (jvp_fn, vjp_fn)


def power_iteration_norm(
    products: JacobianProducts, v: torch.Tensor, *, iterations: int, differentiable: bool = False
) -> torch.Tensor:
    """Per-row ``‖J‖₂`` estimated from ``(v ↦ J v, u ↦ Jᵀ u)`` starting at ``v``; with ``differentiable`` the
    last product keeps its graph (the iterations themselves run without one)."""
    jvp_fn, vjp_fn = products
    v = nn.functional.normalize(v, dim=-1)
    with torch.no_grad():
        for _ in range(iterations):
            v = nn.functional.normalize(vjp_fn(jvp_fn(v)), dim=-1)
    if differentiable:
        return jvp_fn(v).norm(dim=-1)
    with torch.no_grad():
        return jvp_fn(v).norm(dim=-1)


def linear_layers(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


@torch.no_grad()
def network_lipschitz_bound(module: nn.Module) -> float:
    """Product of the layers' exact spectral norms: a global Lipschitz bound of an MLP with 1-Lipschitz
    activations (ReLU, tanh), in the coordinates the network sees."""
    bound = 1.0
    for layer in linear_layers(module):
        bound *= float(torch.linalg.matrix_norm(layer.weight.float(), ord=2))
    return bound


class SpectralProjection:
    """``W ← W / max(‖W‖₂ / cap, 1)`` for every Linear layer (appendix Eq. 8), applied after each step.

    ``‖W‖₂`` is tracked by power iteration with vectors kept between calls, so one call costs a few
    matrix-vector products; :meth:`exact` projects with exact norms (used once at the end of training).
    """

    def __init__(self, module: nn.Module, cap: float, iterations: int = 2, first_iterations: int = 30) -> None:
        self.layers = linear_layers(module)
        self.cap = float(cap)
        self.iterations = iterations
        self.first_iterations = first_iterations
        self._warm = False
        generator = torch.Generator().manual_seed(0)
        self._u = [nn.functional.normalize(torch.randn(l.weight.shape[0], generator=generator), dim=0) for l in self.layers]

    @torch.no_grad()
    def __call__(self) -> None:
        iterations = self.iterations if self._warm else self.first_iterations
        self._warm = True
        for i, layer in enumerate(self.layers):
            w = layer.weight
            u = self._u[i]
            for _ in range(iterations):
                v = nn.functional.normalize(w.t() @ u, dim=0)
                u = nn.functional.normalize(w @ v, dim=0)
            self._u[i] = u
            sigma = torch.dot(u, w @ v)
            w.div_(torch.clamp(sigma / self.cap, min=1.0))

    @torch.no_grad()
    def exact(self) -> None:
        for layer in self.layers:
            sigma = torch.linalg.matrix_norm(layer.weight, ord=2)
            layer.weight.div_(torch.clamp(sigma / self.cap, min=1.0))


def jacobian_spectral_norm(
    fn: Callable[[torch.Tensor], torch.Tensor],
    x: torch.Tensor,
    *,
    iterations: int = 2,
    differentiable: bool = False,
    generator: torch.Generator | None = None,
    init: torch.Tensor | None = None,
) -> torch.Tensor:
    """Per-sample ``‖∂fn/∂x‖₂`` at each row of ``x`` by power iteration (``fn`` acts row-wise).

    With ``differentiable``, the last Jacobian-vector product keeps the graph so the estimate can be
    penalised; the power iterations themselves run without it. ``init`` gives the starting vectors.
    """
    v = init if init is not None else torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
    with torch.no_grad():
        _, pullback = vjp(fn, x.detach())
    products = (lambda t: jvp(fn, (x,), (t,))[1], lambda u: pullback(u)[0])
    return power_iteration_norm(products, v, iterations=iterations, differentiable=differentiable)
