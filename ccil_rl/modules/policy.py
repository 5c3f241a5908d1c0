"""Deterministic BC policies as TorchRL ``Actor``s, with observation and action normalisation inside."""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn
from torchrl.modules import MLP, Actor

from ccil_rl.modules.normalization import Normalizer


class BCPolicyNet(nn.Module):
    """``observation -> action``: standardised inputs, an MLP, outputs mapped onto the actions' range.

    The output scaling is min–max over the training actions once :meth:`fit` has seen them (the release's
    d3rlpy ``MinMaxActionScaler``): demonstrations that use a sliver of the action box — the drone experts
    span about 2% of theirs — are fitted at the resolution they have. Before that it is the action box.
    Either way the action box is the final clamp. ``tanh_output`` squashes into the range (the release's
    d3rlpy policy). ``obs_std_eps`` is added to the input standardisation's standard deviations
    (:class:`~ccil_rl.modules.normalization.Normalizer`).
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        action_low: torch.Tensor,
        action_high: torch.Tensor,
        hidden: Sequence[int] = (64, 64),
        activation: str = "relu",
        tanh_output: bool = False,
        obs_std_eps: float = 0.0,
    ) -> None:
        super().__init__()
        act = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}[activation]
        self.net = MLP(in_features=obs_dim, out_features=action_dim, num_cells=list(hidden), activation_class=act)
        self.obs_norm = Normalizer(obs_dim, std_eps=obs_std_eps)
        self.action_norm = Normalizer(action_dim).set_range(action_low, action_high)
        self.register_buffer("action_low", torch.as_tensor(action_low, dtype=torch.float32).expand(action_dim).clone())
        self.register_buffer("action_high", torch.as_tensor(action_high, dtype=torch.float32).expand(action_dim).clone())
        self.tanh_output = tanh_output

    def fit(
        self, observations: torch.Tensor, actions: torch.Tensor | None = None, weights: torch.Tensor | None = None
    ) -> "BCPolicyNet":
        """Input standardisation from ``observations`` (rows weighted by ``weights``), output range from ``actions``."""
        self.obs_norm.fit(observations, weights)
        if actions is not None:
            self.action_norm.fit_range(actions)
        return self

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        out = self.net(self.obs_norm(observation))
        if self.tanh_output:
            out = torch.tanh(out)
        return torch.clamp(self.action_norm.inverse(out), self.action_low, self.action_high)


def make_bc_policy(
    obs_dim: int,
    action_dim: int,
    action_low: torch.Tensor,
    action_high: torch.Tensor,
    *,
    hidden: Sequence[int] = (64, 64),
    activation: str = "relu",
    tanh_output: bool = False,
    obs_std_eps: float = 0.0,
    observations: torch.Tensor | None = None,
    actions: torch.Tensor | None = None,
    weights: torch.Tensor | None = None,
) -> Actor:
    """A BC :class:`~torchrl.modules.Actor` (``observation`` -> ``action``) fitted to its training set:
    ``observations`` (rows weighted by ``weights``) fit the input standardisation, ``actions`` the output range."""
    net = BCPolicyNet(obs_dim, action_dim, action_low, action_high, hidden, activation, tanh_output, obs_std_eps)
    if observations is not None:
        net.fit(observations, actions, weights)
    elif actions is not None:
        net.action_norm.fit_range(actions)
    return Actor(net, in_keys=["observation"], out_keys=["action"])
