"""The F1TENTH car: f1tenth_gym's single-track vehicle model, its low-level controller and the physics step.

The car follows f1tenth_gym: the CommonRoad single-track ("ST") model with f1tenth_gym's default parameters,
integrated by RK4 at 100 Hz; a low-level controller turns the policy's ``[steering angle, speed]`` into
steering velocity and acceleration, constrained at the start of each physics step and held over it; each
action is held for 5 physics steps (20 Hz control, as the release's wrapper). The ST yaw and slip equations
divide by the speed: at f1tenth_gym's 0.1 m/s switch, RK4 at 0.01 s is unstable up to about 0.4 m/s, and in
reverse those modes grow without bound, so the kinematic model is used below 0.5 m/s and in reverse (the
switch later f1tenth_gym versions use).

States are ``[..., 7]``: ``[x, y, δ, v, ψ, ψ̇, β]`` (position of the centre of the car, steering angle,
speed, yaw, yaw rate, slip angle). Nothing here knows the track; walls enter in :mod:`.env`.
"""
from __future__ import annotations

import math

import torch

# vehicle parameters: f1tenth_gym's defaults
MU, C_SF, C_SR = 1.0489, 4.718, 5.4562
LF, LR, H_COG = 0.15875, 0.17145, 0.074
MASS, I_Z = 3.74, 0.04712
STEER_MIN, STEER_MAX = -0.4189, 0.4189
STEER_VEL_MIN, STEER_VEL_MAX = -3.2, 3.2
V_SWITCH, A_MAX = 7.319, 9.51
V_MIN, V_MAX = -5.0, 20.0
CAR_WIDTH, CAR_LENGTH = 0.31, 0.58
WHEELBASE = LF + LR
GRAVITY = 9.81
KINEMATIC_BELOW = 0.5  # m/s; reversing is kinematic too (see the module docstring)

PHYSICS_DT = 0.01
ACTION_REPEAT = 5
STATE_DIM = 7


def _single_track_matrix() -> torch.Tensor:
    """``[7, 12]`` matrix ``M``: with ``p = state @ M`` and ``c = p[:6] + a·p[6:]`` viewed as ``[3, 2]``, the
    yaw and slip rates are ``(ψ̈, β̇) = c[0] + c[1]/v + c[2]/v²``.

    The ST model's yaw and slip equations are linear in (ψ̇, β, δ), with coefficients affine in the
    acceleration a (through the axle loads) and polynomial in 1/v:
    ``ψ̈ = A ψ̇ / v + B β + C δ`` and ``β̇ = D ψ̇ / v² − ψ̇ + (E β + F δ) / v``.
    """
    k = MU * MASS / (I_Z * WHEELBASE)
    c = MU / WHEELBASE
    # (power of 1/v, rate: 0 yaw / 1 slip, state column, weights of front = g·lr − a·h and rear = g·lf + a·h)
    terms = (
        (1, 0, 5, -k * LF**2 * C_SF, -k * LR**2 * C_SR),  # A
        (0, 0, 6, -k * LF * C_SF, k * LR * C_SR),  # B
        (0, 0, 2, k * LF * C_SF, 0.0),  # C
        (2, 1, 5, -c * C_SF * LF, c * C_SR * LR),  # D
        (1, 1, 6, -c * C_SF, -c * C_SR),  # E
        (1, 1, 2, c * C_SF, 0.0),  # F
    )
    matrix = torch.zeros(STATE_DIM, 12, dtype=torch.float64)
    for power, rate, column, w_front, w_rear in terms:
        matrix[column, 2 * power + rate] = w_front * GRAVITY * LR + w_rear * GRAVITY * LF
        matrix[column, 6 + 2 * power + rate] = (w_rear - w_front) * H_COG
    matrix[5, 1] = -1.0  # the −ψ̇ of β̇
    return matrix.float()


_ST_MATRIX = _single_track_matrix()


def constrain_inputs(
    state: torch.Tensor, steer_vel: torch.Tensor, accel: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """CommonRoad's steering and acceleration constraints on the inputs ``[...]`` at ``state [..., 7]``."""
    delta, v = state[..., 2], state[..., 3]
    steer_vel = steer_vel.clamp(STEER_VEL_MIN, STEER_VEL_MAX)
    if delta.numel() and delta.abs().amax().item() >= STEER_MAX:
        at_stop = (delta.abs() >= STEER_MAX) & (steer_vel * delta >= 0)
        steer_vel = torch.where(at_stop, 0.0, steer_vel)
    accel = torch.minimum(accel.clamp(-A_MAX, A_MAX), (A_MAX * V_SWITCH) / v.clamp(min=V_SWITCH))
    if v.numel() and (v.amin().item() <= V_MIN or v.amax().item() >= V_MAX):
        at_limit = ((v <= V_MIN) & (accel <= 0)) | ((v >= V_MAX) & (accel >= 0))
        accel = torch.where(at_limit, 0.0, accel)
    return steer_vel, accel


def vehicle_derivative(state: torch.Tensor, steer_vel: torch.Tensor, accel: torch.Tensor) -> torch.Tensor:
    """d/dt of ``state [..., 7]`` under constrained inputs ``[...]``: the ST model, kinematic below 0.5 m/s."""
    v = state[..., 3]
    slow = v < KINEMATIC_BELOW if v.numel() and v.amin().item() < KINEMATIC_BELOW else None
    if slow is not None and bool(slow.all()):
        return _kinematic_derivative(state, steer_vel, accel)
    speed = torch.where(slow, 1.0, v) if slow is not None else v
    inv = speed.reciprocal().unsqueeze(-1)
    parts = state @ _ST_MATRIX.to(state)
    coef = torch.addcmul(parts[..., :6], accel.unsqueeze(-1), parts[..., 6:])
    rates = torch.addcmul(coef[..., 0:2], torch.addcmul(coef[..., 2:4], coef[..., 4:6], inv), inv)
    velocity = torch.view_as_real(torch.polar(speed, state[..., 4] + state[..., 6]))
    inputs = torch.stack((steer_vel, accel), dim=-1)
    dynamic = torch.cat((velocity, inputs, state[..., 5:6], rates), dim=-1)
    if slow is None:
        return dynamic
    return torch.where(slow.unsqueeze(-1), _kinematic_derivative(state, steer_vel, accel), dynamic)


def _kinematic_derivative(state: torch.Tensor, steer_vel: torch.Tensor, accel: torch.Tensor) -> torch.Tensor:
    delta, v, psi = state[..., 2], state[..., 3], state[..., 4]
    tan = delta.tan()
    yaw_acc = accel / WHEELBASE * tan + v / (WHEELBASE * delta.cos() ** 2) * steer_vel
    return torch.stack(
        (v * psi.cos(), v * psi.sin(), steer_vel, accel, v / WHEELBASE * tan, yaw_acc, torch.zeros_like(v)), dim=-1
    )


def low_level_control(action: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """f1tenth_gym's controller: ``[steering angle, speed]`` targets -> (steering velocity, acceleration)."""
    steer_diff = action[..., 0] - state[..., 2]
    steer_vel = torch.where(steer_diff.abs() > 1e-4, torch.sign(steer_diff) * STEER_VEL_MAX, 0.0)
    v = state[..., 3]
    vel_diff = action[..., 1] - v
    gain = torch.where(v > 0, 10.0 * A_MAX, 2.0 * A_MAX) / torch.where(vel_diff > 0, V_MAX, -V_MIN)
    return steer_vel, gain * vel_diff


def physics_step(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """One RK4 step of 0.01 s. The controller's inputs, constrained at the step's start, are held over it."""
    steer_vel, accel = constrain_inputs(state, *low_level_control(action, state))
    h = PHYSICS_DT
    k1 = vehicle_derivative(state, steer_vel, accel)
    k2 = vehicle_derivative(torch.add(state, k1, alpha=0.5 * h), steer_vel, accel)
    k3 = vehicle_derivative(torch.add(state, k2, alpha=0.5 * h), steer_vel, accel)
    k4 = vehicle_derivative(torch.add(state, k3, alpha=h), steer_vel, accel)
    return torch.add(state, torch.add(k1, k2 + k3, alpha=2.0).add_(k4), alpha=h / 6.0)


def wrap_yaw(state: torch.Tensor) -> torch.Tensor:
    """The state with its yaw wrapped to [0, 2π) (only its sine and cosine enter the dynamics)."""
    yaw = state[..., 4:5]
    return torch.cat((state[..., :4], yaw - (2 * math.pi) * torch.floor(yaw / (2 * math.pi)), state[..., 5:]), dim=-1)


def clip_action(action: torch.Tensor) -> torch.Tensor:
    """The action clamped to the box ``[±0.4189 rad] × [−5, 20] m/s``."""
    return torch.stack((action[..., 0].clamp(STEER_MIN, STEER_MAX), action[..., 1].clamp(V_MIN, V_MAX)), dim=-1)
