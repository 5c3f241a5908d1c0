"""The release's F1TENTH expert: pure pursuit on the track's centreline at a constant speed.

It steers towards the centreline point one lookahead distance ahead of the car's nearest centreline point,
with the pure-pursuit curvature ``2·y / d²`` (``y`` the point's lateral offset in the car frame, ``d`` its
distance) scaled by ``turn_kp``. It needs the car's pose, which the 62-value observation lacks, so it reads
the env's ``state``; learned policies read ``observation`` only.
"""
from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from ccil_rl.envs.f1tenth import DEFAULT_TRACK, STEER_MAX, STEER_MIN, WHEELBASE, Track, make_track

LOOKAHEAD = 1.0
SPEED = 4.0
TURN_KP = 1.1


class PurePursuitNet(nn.Module):
    """``state [..., 7] -> action [..., 2]`` (steering angle, speed), batched."""

    def __init__(self, track: Track, lookahead: float = LOOKAHEAD, speed: float = SPEED, turn_kp: float = TURN_KP):
        super().__init__()
        if lookahead <= 0:
            raise ValueError(f"lookahead: expected a positive distance, got {lookahead}")
        self.track = track
        self.ahead = max(1, round(lookahead / track.spacing))
        self.speed = speed
        self.turn_kp = turn_kp

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        yaw = state[..., 4]
        line = self.track.centreline
        target = line[(self.track.nearest_index(state[..., :2]) + self.ahead) % line.shape[0]]
        dx, dy = (target - state[..., :2]).unbind(-1)
        lateral = -yaw.sin() * dx + yaw.cos() * dy
        curvature = 2.0 * lateral / (dx**2 + dy**2).clamp(min=1e-6)
        steer = (self.turn_kp * torch.atan(WHEELBASE * curvature)).clamp(STEER_MIN, STEER_MAX)
        return torch.stack((steer, torch.full_like(steer, self.speed)), dim=-1)


def make_f1tenth_expert(track: str = DEFAULT_TRACK, **kwargs) -> TensorDictModule:
    """The expert as a TensorDictModule reading ``state`` and writing ``action``."""
    return TensorDictModule(PurePursuitNet(make_track(track), **kwargs), in_keys=["state"], out_keys=["action"])
