"""Lipschitz figures of MLPs: exact network bounds, spectral-norm projection, local Jacobian norms.

All estimates of ``‖J‖₂`` at data points use power iteration with Jacobian-vector products
(``torch.func.jvp`` / ``vjp``), never a full Jacobian.
"""
from __future__ import annotations

from typing import Callable

import torch
from torch import nn
from torch.func import jvp, vjp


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
    v = nn.functional.normalize(v, dim=-1)
    with torch.no_grad():
        x0 = x.detach()
        _, pullback = vjp(fn, x0)
        for _ in range(iterations):
            _, u = jvp(fn, (x0,), (v,))
            (v,) = pullback(u)
            v = nn.functional.normalize(v, dim=-1)
    if differentiable:
        _, jv = jvp(fn, (x,), (v,))
    else:
        with torch.no_grad():
            _, jv = jvp(fn, (x.detach(),), (v,))
    return jv.norm(dim=-1)
