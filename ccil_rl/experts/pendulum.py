"""The appendix's pendulum expert: LQR near the top, energy shaping everywhere else."""
from __future__ import annotations

import math

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from ccil_rl.envs.pendulum import GRAVITY, MAX_TORQUE, angle

LQR_GAINS = (20.11, 7.08)
LQR_REGION = 0.1


class PendulumExpertNet(nn.Module):
    """``observation [..., 3] -> torque [..., 1]``, clamped to [−3, 3] (appendix D.1)."""

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        theta = angle(observation)
        omega = observation[..., 2]
        lqr = -LQR_GAINS[0] * (theta - math.pi) - LQR_GAINS[1] * omega
        energy = 0.5 * omega**2 - GRAVITY * torch.cos(theta)
        shaping = -omega * (energy - GRAVITY)
        torque = torch.where((theta - math.pi).abs() < LQR_REGION, lqr, shaping)
        return torque.clamp(-MAX_TORQUE, MAX_TORQUE).unsqueeze(-1)


def make_pendulum_expert() -> TensorDictModule:
    """The expert as a TensorDictModule reading ``observation`` and writing ``action``."""
    return TensorDictModule(PendulumExpertNet(), in_keys=["observation"], out_keys=["action"])
