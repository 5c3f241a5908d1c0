"""The drone expert: a batched cascaded PID tracker in the style of DSL's ``DSLPIDControl`` for the Crazyflie.

Position loop: ``F = P⊙(target − p) − D⊙v + (0, 0, m·g)``; the collective thrust is ``max(0, F·z_body)``
and the desired attitude has its z-axis along F and zero yaw. Attitude loop: the rotation error
``vee(R_dᵀR − RᵀR_d)`` and the body rate give the torques ``−P_t⊙e_R − D_t⊙ω`` (clipped to ±3200), which the
cf2x mixer adds to the thrust in PWM units; PWM is clipped to [20000, 65535] and mapped to RPM.

The controller is stateless: the integral terms of DSL's controller are left out (this simulator has no
unmodelled force for them to cancel and the gravity feed-forward is exact), and the rate term uses the body
rate from the observation instead of a finite difference of roll-pitch-yaw. It reads ``observation`` and the
env's ``target``. With ``actuation_noise_rpm > 0`` it also writes ``applied_action``, its command with
``σ·N(0, 1)`` RPM added, which the env executes while ``action`` (the label) stays clean — the release's
demonstrations (σ = 0.1 RPM).
"""
from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from ccil_rl.envs.drone import ANG_VEL, KF, MAX_RPM, POS, QUAT, VEL, WEIGHT, action_from_rpm, quat_to_matrix

POSITION_P = (0.4, 0.4, 1.25)
POSITION_D = (0.2, 0.2, 0.5)
ATTITUDE_P = (70000.0, 70000.0, 60000.0)
ATTITUDE_D = (20000.0, 20000.0, 12000.0)
MAX_TORQUE_PWM = 3200.0
PWM_RANGE = (20000.0, 65535.0)
PWM_TO_RPM_SCALE = 0.2685
PWM_TO_RPM_CONST = 4070.3
MIXER = ((-0.5, -0.5, -1.0), (-0.5, 0.5, 1.0), (0.5, 0.5, -1.0), (0.5, -0.5, 1.0))
RELEASE_ACTUATION_NOISE_RPM = 0.1


def _vee(m: torch.Tensor) -> torch.Tensor:
    return torch.stack((m[..., 2, 1], m[..., 0, 2], m[..., 1, 0]), dim=-1)


def pid_rpm(observation: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Motor RPMs ``[..., 4]`` that steer drones in ``observation [..., 21]`` towards ``target [..., 3]``."""
    t = observation.new_tensor
    quat = observation[..., QUAT]
    rot = quat_to_matrix(quat / quat.norm(dim=-1, keepdim=True))
    force = t(POSITION_P) * (target - observation[..., POS]) - t(POSITION_D) * observation[..., VEL]
    force = force + t((0.0, 0.0, WEIGHT))
    thrust = (force * rot[..., :, 2]).sum(-1).clamp(min=0.0)
    thrust_pwm = ((thrust / (4 * KF)).sqrt() - PWM_TO_RPM_CONST) / PWM_TO_RPM_SCALE
    z_axis = force / force.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    heading = t((1.0, 0.0, 0.0)).expand_as(z_axis)
    y_axis = torch.linalg.cross(z_axis, heading)
    y_axis = y_axis / y_axis.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    x_axis = torch.linalg.cross(y_axis, z_axis)
    desired = torch.stack((x_axis, y_axis, z_axis), dim=-1)
    error = _vee(desired.transpose(-1, -2) @ rot - rot.transpose(-1, -2) @ desired)
    omega = (observation[..., ANG_VEL].unsqueeze(-2) @ rot).squeeze(-2)
    torque = (-t(ATTITUDE_P) * error - t(ATTITUDE_D) * omega).clamp(-MAX_TORQUE_PWM, MAX_TORQUE_PWM)
    pwm = (thrust_pwm.unsqueeze(-1) + torque @ t(MIXER).T).clamp(*PWM_RANGE)
    return PWM_TO_RPM_SCALE * pwm + PWM_TO_RPM_CONST


class DronePIDNet(nn.Module):
    """``(observation, target) -> action`` (normalised RPMs), plus ``applied_action`` with execution noise."""

    def __init__(self, actuation_noise_rpm: float = 0.0, seed: int = 0) -> None:
        super().__init__()
        if actuation_noise_rpm < 0:
            raise ValueError(f"actuation_noise_rpm must be non-negative, got {actuation_noise_rpm}")
        self.actuation_noise_rpm = float(actuation_noise_rpm)
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, observation: torch.Tensor, target: torch.Tensor):
        rpm = pid_rpm(observation, target)
        action = action_from_rpm(rpm)
        if self.actuation_noise_rpm == 0:
            return action
        noise = torch.randn(rpm.shape, generator=self.generator, dtype=rpm.dtype).to(rpm.device)
        noisy = (rpm + self.actuation_noise_rpm * noise).clamp(0.0, MAX_RPM)
        return action, action_from_rpm(noisy)


def make_drone_expert(actuation_noise_rpm: float = 0.0, seed: int = 0) -> TensorDictModule:
    """The PID expert as a TensorDictModule: ``observation``, ``target`` -> ``action`` (and ``applied_action``)."""
    out_keys = ["action", "applied_action"] if actuation_noise_rpm > 0 else ["action"]
    return TensorDictModule(
        DronePIDNet(actuation_noise_rpm, seed), in_keys=["observation", "target"], out_keys=out_keys
    )
