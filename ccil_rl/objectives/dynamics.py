"""``DynamicsLoss``: residual MSE plus one continuity option (``ccil-method`` §2), as a TorchRL LossModule.

Every quantity lives in the network's own coordinates — normalised ``(s, a)`` in, normalised residual
out — so the Lipschitz constant ``L`` and the perturbation size ``σ`` mean the same thing in every term.

The options (``NoContinuity``, ``SpectralCap``, ``SamplingPenalty``, ``JacobianPenalty``, ``Slack``) and their
loss terms are :mod:`ccil_rl.objectives.continuity`; the loss computes the batch's residual errors and adds the
option's terms.

The diagnostic ``mse`` is always the unweighted per-dimension mean ``E[mean_d (g(x) − t)²]``, comparable across
options; with ``Slack``, ``kept_fraction`` is the share of the batch with ``w > 0.5``
(:meth:`DynamicsLoss.keep_weights` gives the weights themselves).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, dispatch
from tensordict.utils import NestedKey
from torch import nn
from torchrl.objectives import LossModule

from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.objectives.continuity import Continuity, FitBatch, NoContinuity, option_name


class DynamicsLoss(LossModule):
    """Loss of a :class:`ResidualDynamics` wrapped in a TensorDictModule.

    Args:
        dynamics_module: ``make_dynamics_module(model)``.
        continuity: the continuity option (:mod:`ccil_rl.objectives.continuity`; from a config node,
            :func:`~ccil_rl.objectives.continuity.make_continuity`); default :class:`NoContinuity`.
        network: the option's own trainable network (the :class:`~ccil_rl.modules.slack.SlackNetwork` of
            ``Slack``); default: the one ``continuity.make_network`` makes.

    Returns a TensorDict with ``loss_dynamics`` (and ``loss_lipschitz``, ``loss_slack`` where they apply)
    plus the diagnostics ``mse`` (unweighted) and the option's (``lipschitz_violation``, ``kept_fraction``).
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
        continuity: Continuity | None = None,
        network: nn.Module | None = None,
    ) -> None:
        super().__init__()
        continuity = NoContinuity() if continuity is None else continuity
        if not isinstance(continuity, Continuity):
            raise TypeError(f"continuity must be an option of ccil_rl.objectives.continuity (make_continuity builds "
                            f"one from a config node), got {continuity!r}")
        continuity.validate()
        if network is not None and not continuity.uses_network:
            raise ValueError(f"continuity {type(continuity).__name__} trains no network of its own; got a network")
        self.dynamics_module = dynamics_module
        self.continuity = continuity
        self.continuity_network = network if network is not None else continuity.make_network(self.model)

    @property
    def model(self) -> ResidualDynamics:
        return self.dynamics_module.module

    @property
    def in_keys(self):
        return [self.tensor_keys.observation, self.tensor_keys.action, self.tensor_keys.next_observation]

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @torch.no_grad()
    def keep_weights(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The keep-weights ``w(s) ∈ (0, 1)`` of a batch (shape ``[N]``, detached); a sample with ``w > 0.5``
        counts as kept. Only for an option with keep-weights (``Slack``)."""
        obs = tensordict.get(self.tensor_keys.observation)
        weights = self.continuity.keep_weights(self.continuity_network, self.model.obs_norm(obs))
        if weights is None:
            raise ValueError(f"keep_weights needs an option with keep-weights (slack), got {option_name(self.continuity)!r}")
        return weights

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
        out.update(self.continuity.terms(FitBatch(model, self.continuity_network, obs, x, gx, sq_error, mse)))
        return TensorDict(out, batch_size=[])
