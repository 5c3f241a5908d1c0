"""``DynamicsLoss``: residual MSE plus one continuity option (``ccil-method`` §2), as a TorchRL LossModule.

Every quantity lives in the network's own coordinates — normalised ``(s, a)`` in, normalised residual
out — so the Lipschitz constant ``L`` and the perturbation size ``σ`` mean the same thing in every term.

Options:
    ``none``      plain MSE.
    ``spectral``  plain MSE; the caller projects every layer to ``‖W‖₂ ≤ cap`` after each step
                  (:class:`~ccil_rl.modules.lipschitz.SpectralProjection`).
    ``sampling``  ``λ · E_Δ max(‖g(x+Δ) − g(x)‖ / ‖Δ‖ − L, 0)``, Δ ~ N(0, σ²I) (appendix Eq. 9).
    ``jacobian``  ``λ · max(‖J_g(x)‖₂ − L, 0)`` at data points, ‖J‖₂ by power iteration with JVPs.
    ``slack``     paper Eq. 3, with per-sample keep-weights w(s) ∈ (0, 1) from a :class:`SlackNetwork`:
                  ``E[ w·( ‖g(x) − t‖² + λ·v(x) ) ] + β·E[1 − w]``, where ``t`` is the normalised residual
                  target, ``‖·‖²`` the squared L2 norm summed over the output dimensions (not averaged),
                  ``v`` the hinge of the chosen Lipschitz penalty (``slack_penalty``: the ``sampling`` or
                  ``jacobian`` violation above, or ``none`` for v = 0) and β the cost per skipped sample.
                  A sample is dropped (its weight's logit pushed down) iff ``‖g(x) − t‖² + λ·v(x) > β``.
                  Reported as ``loss_dynamics = E[w·‖g(x) − t‖²]``, ``loss_lipschitz = λ·E[w·v]`` (on a
                  random ``penalty_fraction`` of the batch, an unbiased estimate) and ``loss_slack = β·E[1 − w]``.

The diagnostic ``mse`` is always the unweighted per-dimension mean ``E[mean_d (g(x) − t)²]``, comparable across
options; with ``slack``, ``kept_fraction`` is the share of the batch with ``w > 0.5``
(:meth:`DynamicsLoss.keep_weights` gives the weights themselves).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, dispatch
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.modules.lipschitz import linearize_mlp, power_iteration_norm
from ccil_rl.modules.slack import SlackNetwork

CONTINUITY_OPTIONS = ("none", "spectral", "sampling", "jacobian", "slack")


class DynamicsLoss(LossModule):
    """Loss of a :class:`ResidualDynamics` wrapped in a TensorDictModule.

    Args:
        dynamics_module: ``make_dynamics_module(model)``.
        continuity: one of ``none | spectral | sampling | jacobian | slack``.
        lipschitz: target ``L`` of the penalties (normalised coordinates).
        penalty_weight: ``λ`` of the penalties.
        sampling_sigma: ``σ`` of the sampling penalty's perturbations.
        num_samples: perturbations per data point for the sampling penalty.
        power_iterations: power-iteration steps of the Jacobian penalty.
        penalty_fraction: share of each batch on which the Lipschitz penalty is evaluated (a random subset:
            an unbiased estimate of the same mean at a fraction of the cost).
        slack_network: the :class:`SlackNetwork` (required for ``slack``).
        slack_cost: ``β``, the cost per skipped sample.
        slack_penalty: the Lipschitz penalty used on kept samples with ``slack``.

    Returns a TensorDict with ``loss_dynamics`` (and ``loss_lipschitz``, ``loss_slack`` where they apply)
    plus the diagnostics ``mse`` (unweighted) and, for slack, ``kept_fraction``.
    """

    @dataclass
    class _AcceptedKeys:
        observation: NestedKey = "observation"
        action: NestedKey = "action"
        next_observation: NestedKey = ("next", "observation")

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_dynamics", "loss_lipschitz", "loss_slack"]

    def __init__(
        self,
        dynamics_module: TensorDictModule,
        *,
        continuity: str = "none",
        lipschitz: float = 2.0,
        penalty_weight: float = 1e-3,
        sampling_sigma: float = 3e-4,
        num_samples: int = 5,
        power_iterations: int = 2,
        penalty_fraction: float = 1.0,
        slack_network: SlackNetwork | None = None,
        slack_cost: float = 0.1,
        slack_penalty: str = "sampling",
    ) -> None:
        super().__init__()
        if continuity not in CONTINUITY_OPTIONS:
            raise ValueError(f"continuity must be one of {CONTINUITY_OPTIONS}, got {continuity!r}")
        if continuity == "slack" and slack_network is None:
            raise ValueError("continuity='slack' needs a slack_network")
        if slack_penalty not in ("sampling", "jacobian", "none"):
            raise ValueError(f"slack_penalty must be sampling, jacobian or none, got {slack_penalty!r}")
        self.dynamics_module = dynamics_module
        self.slack_network = slack_network
        self.continuity = continuity
        self.lipschitz = lipschitz
        self.penalty_weight = penalty_weight
        self.sampling_sigma = sampling_sigma
        self.num_samples = num_samples
        self.power_iterations = power_iterations
        if not 0.0 < penalty_fraction <= 1.0:
            raise ValueError(f"penalty_fraction must be in (0, 1], got {penalty_fraction}")
        self.penalty_fraction = penalty_fraction
        self.slack_cost = slack_cost
        self.slack_penalty = slack_penalty

    @property
    def model(self) -> ResidualDynamics:
        return self.dynamics_module.module

    @property
    def in_keys(self):
        return [self.tensor_keys.observation, self.tensor_keys.action, self.tensor_keys.next_observation]

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def _sampling_violation(self, x: torch.Tensor, gx: torch.Tensor) -> torch.Tensor:
        """Per-sample mean hinge of finite-difference ratios around ``x``."""
        noise = self.sampling_sigma * torch.randn((self.num_samples, *x.shape), dtype=x.dtype, device=x.device)
        g_pert = self.model.net(x.unsqueeze(0) + noise)
        ratio = (g_pert - gx.unsqueeze(0)).norm(dim=-1) / noise.norm(dim=-1).clamp_min(1e-12)
        return (ratio - self.lipschitz).clamp_min(0).mean(0)

    def _jacobian_violation(self, x: torch.Tensor) -> torch.Tensor:
        _, products = linearize_mlp(self.model.net, x)
        sigma = power_iteration_norm(products, torch.randn(x.shape, dtype=x.dtype, device=x.device),
                                     iterations=self.power_iterations, differentiable=True)
        return (sigma - self.lipschitz).clamp_min(0)

    @torch.no_grad()
    def keep_weights(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The slack keep-weights ``w(s) ∈ (0, 1)`` of a batch (shape ``[N]``, detached); a sample with
        ``w > 0.5`` counts as kept. Only for ``continuity='slack'``."""
        if self.continuity != "slack":
            raise ValueError(f"keep_weights needs continuity='slack', got {self.continuity!r}")
        obs = tensordict.get(self.tensor_keys.observation)
        return self.slack_network(self.model.obs_norm(obs))

    def kept_fraction(self, tensordict: TensorDictBase) -> float:
        """Share of the batch's samples the slack keeps (``w > 0.5``), as ``kept_fraction`` reports it."""
        return float((self.keep_weights(tensordict) > 0.5).float().mean())

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get(self.tensor_keys.observation)
        action = tensordict.get(self.tensor_keys.action)
        nxt = tensordict.get(self.tensor_keys.next_observation)
        model = self.model
        x = model.normalized_inputs(obs, action)
        target = model.normalized_residual(obs, nxt)
        gx = model.net(x)
        sq_error = (gx - target).pow(2)
        mse = sq_error.mean(-1)
        out = {"mse": mse.mean().detach()}
        penalty = self.continuity
        weights = None
        if self.continuity == "slack":
            # paper Eq. 3: the squared L2 norm of the residual error (summed over dimensions), weighted by w
            weights = self.slack_network(model.obs_norm(obs))
            out["loss_dynamics"] = (weights * sq_error.sum(-1)).mean()
            out["loss_slack"] = self.slack_cost * (1 - weights).mean()
            out["kept_fraction"] = (weights > 0.5).float().mean().detach()
            penalty = self.slack_penalty
        else:
            out["loss_dynamics"] = mse.mean()
        if penalty in ("sampling", "jacobian"):
            if self.penalty_fraction < 1.0:
                subset = torch.randperm(x.shape[0], device=x.device)[: max(1, round(self.penalty_fraction * x.shape[0]))]
                x, gx = x[subset], gx[subset]
                weights = None if weights is None else weights[subset]
            violation = self._sampling_violation(x, gx) if penalty == "sampling" else self._jacobian_violation(x)
            if weights is not None:
                violation = weights * violation
            out["loss_lipschitz"] = self.penalty_weight * violation.mean()
            out["lipschitz_violation"] = violation.mean().detach()
        return TensorDict(out, batch_size=[])
