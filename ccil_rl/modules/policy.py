"""Deterministic BC policies as TorchRL ``Actor``s, with observation and action normalisation inside."""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn
from torchrl.modules import MLP, Actor

from ccil_rl.modules.normalization import Normalizer


class BCPolicyNet(nn.Module):
    """``observation -> action``: standardised inputs, an MLP, outputs mapped onto the action box.

    ``tanh_output`` squashes into the box (the release's d3rlpy policy); otherwise the output is clamped
    to the box only at evaluation time by the environment. ``obs_std_eps`` is added to the input
    standardisation's standard deviations (:class:`~ccil_rl.modules.normalization.Normalizer`).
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
        self.tanh_output = tanh_output

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        out = self.net(self.obs_norm(observation))
        if self.tanh_output:
            out = torch.tanh(out)
        return self.action_norm.inverse(out)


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
) -> Actor:
    """A BC :class:`~torchrl.modules.Actor` (``observation`` -> ``action``); ``observations`` fit the input
    standardisation."""
    net = BCPolicyNet(obs_dim, action_dim, action_low, action_high, hidden, activation, tanh_output, obs_std_eps)
    if observations is not None:
        net.obs_norm.fit(observations)
    return Actor(net, in_keys=["observation"], out_keys=["action"])
