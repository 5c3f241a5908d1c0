"""Batched pure-torch Crazyflie 2.x quadrotor: the system of gym-pybullet-drones' ``cf2x`` and the paper's tasks.

**Model.** A rigid body (mass 0.027 kg, inertia diag(1.4e-5, 1.4e-5, 2.17e-5) kg·m²) with four motors of thrust
``kf·rpm²`` and drag torque ``km·rpm²`` at arm length L = 0.0397 m in the X configuration, under gravity
g = 9.8 m/s²; no aerodynamic drag or ground effect (the paper's setup used neither). Motors 0–3 sit at
(+x, −y), (−x, −y), (−x, +y), (+x, +y) times L/√2, so the body torques are
``τx = L/√2·(−F0 − F1 + F2 + F3)``, ``τy = L/√2·(−F0 + F1 + F2 − F3)``, ``τz = km·(−r0² + r1² − r2² + r3²)``:
the geometry that the DSL PID mixer assumes (the roll sign of gym-pybullet-drones' old explicit "DYN" mode
disagreed with it and was corrected upstream).

**Integrator.** Control and physics at 240 Hz. One step of dt = 1/240 s is semi-implicit Euler, as the DYN mode:
the velocity is advanced first and the position with the new velocity. The rotation is its Lie-group analogue:
the body-frame angular momentum takes the torque impulse, ``L = Jω + τ·dt``, the attitude quaternion turns by
the exact rotation ``ΔR = exp(J⁻¹L·dt)`` (renormalised), and the new body rate is ``ω' = J⁻¹ΔRᵀL``, the same
momentum seen from the turned body. To first order in dt this is explicit Euler on ``ω̇ = J⁻¹(τ − ω × Jω)``,
but it keeps the world-frame angular momentum exactly when there is no torque, so a spinning drone stays
finite where explicit Euler's gyroscopic term diverges.
The ground is a plane at the height of the resting drone's centre: a step that ends below it puts the drone
on it with zero linear and angular velocity (an inelastic landing; touching it does not end an episode, as in
the authors' fork).

**Actions** are the four motors' normalised speeds a ∈ [−1, 1]: −1 → 0 RPM, 0 → hover RPM, 1 → maximum RPM
(thrust-to-weight 2.25), piecewise linear and clipped.

**Observation** (21 values): position (3), quaternion x, y, z, w (4), roll-pitch-yaw (3), linear velocity (3),
angular velocity in the world frame (3), the last applied action (4) — the release's 20-value drone state,
with normalised actions instead of raw RPMs — and the elapsed fraction of the episode τ = t/T (1). The target
each task tracks is a function of τ and the episode's start, so τ is what lets a feed-forward policy know
where the target is; the release's policies lacked it. The env also emits ``state`` (the clean observation,
which it integrates, so observation transforms never change the physics), ``target`` (the target position
at this instant, which the expert tracks) and ``course`` (the episode's start, goal and radius).

**Tasks** (the authors' fork): ``hover`` goes from the start to (0, 0, 0.7) along a straight line covered in the
first 85% of the episode; ``circle`` traces a circle of radius 0.3 m, 0.1 m above the start, 1.025 times;
``flythrough`` goes to (0, −1.8, 0.45) in 80% of the episode through a gate at y = −1 (two posts of boxes at
x = ±0.3 and a bar on top, as the fork's ``FlyThruGateAviary``); touching the gate terminates the episode.
Reward ``−‖target − position‖²`` after each step. Resets: position noise N(0, 0.002²), linear and angular
velocity noise N(0, 0.005²), goal and radius noise N(0, 0.002²); 20 s episodes (4800 steps).
"""
from __future__ import annotations

import functools
import math
import random
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase, StepCounter, TransformedEnv

MASS = 0.027
ARM = 0.0397
INERTIA = (1.4e-5, 1.4e-5, 2.17e-5)
KF = 3.16e-10
KM = 7.94e-12
G = 9.8
WEIGHT = MASS * G
THRUST_TO_WEIGHT = 2.25
HOVER_RPM = math.sqrt(WEIGHT / (4 * KF))
MAX_RPM = math.sqrt(THRUST_TO_WEIGHT * WEIGHT / (4 * KF))
CONTROL_HZ = 240
DT = 1.0 / CONTROL_HZ
EPISODE_SECONDS = 20
EPISODE_STEPS = EPISODE_SECONDS * CONTROL_HZ
COLLISION_RADIUS = 0.06
COLLISION_HALF_HEIGHT = 0.0125
GROUND_Z = COLLISION_HALF_HEIGHT
INIT_POSITION = (0.0, 0.0, GROUND_Z + 0.1)
POSITION_NOISE = 0.002
VELOCITY_NOISE = 0.005
COURSE_NOISE = 0.002

OBS_DIM = 21
ACTION_DIM = 4
POS, QUAT, RPY, VEL, ANG_VEL, LAST_ACTION, PHASE = (
    slice(0, 3), slice(3, 7), slice(7, 10), slice(10, 13), slice(13, 16), slice(16, 20), slice(20, 21)
)
COURSE_DIM = 7  # start (3), goal (3), radius (1)
OBS_DIM_WITHOUT_PROGRESS = PHASE.start  # the release's observation: the episode progress τ left out

# axis-aligned boxes (centre xyz, half-extent xyz): the two posts of ten 5 cm cubes and the 0.8 m bar on top
GATE_BOXES = (
    (-0.3, -1.0, 0.245, 0.025, 0.025, 0.25),
    (0.3, -1.0, 0.245, 0.025, 0.025, 0.25),
    (0.0, -1.0, 0.55, 0.4, 0.025, 0.025),
)
GATE_Y = -1.0


@dataclass(frozen=True)
class Course:
    """What a task asks of the drone: a straight line to ``goal`` covered in ``reach_fraction`` of the episode,
    or a circle of ``radius`` traced ``turns`` times ``climb`` above the start; ``gate``: the fly-through gate."""

    kind: str
    goal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reach_fraction: float = 1.0
    radius: float = 0.0
    turns: float = 1.0
    climb: float = 0.0
    gate: bool = False


COURSES: dict[str, Course] = {
    "hover": Course("line", goal=(0.0, 0.0, 0.7), reach_fraction=0.85),
    "circle": Course("circle", radius=0.3, turns=1.025, climb=0.1),
    "flythrough": Course("line", goal=(0.0, -1.8, 0.45), reach_fraction=0.8, gate=True),
}


def rpm_from_action(action: torch.Tensor) -> torch.Tensor:
    """Normalised motor commands (clipped to [−1, 1]) to RPM: −1 → 0, 0 → hover, 1 → maximum."""
    a = action.clamp(-1.0, 1.0)
    return torch.where(a <= 0, HOVER_RPM * (1 + a), HOVER_RPM + a * (MAX_RPM - HOVER_RPM))


def action_from_rpm(rpm: torch.Tensor) -> torch.Tensor:
    """The inverse of :func:`rpm_from_action` on [0, MAX_RPM]."""
    return torch.where(rpm <= HOVER_RPM, rpm / HOVER_RPM - 1, (rpm - HOVER_RPM) / (MAX_RPM - HOVER_RPM))


def _bilinear(coefficients: dict[tuple[int, int], tuple[float, ...]]) -> torch.Tensor:
    """The ``[16, k]`` matrix ``C`` with ``(u ⊗ v).flatten() @ C = f(u, v)`` for a bilinear ``f`` given by the
    coefficient of each product ``u_i·v_j``."""
    out = torch.zeros(16, len(next(iter(coefficients.values()))), dtype=torch.float64)
    for (i, j), row in coefficients.items():
        out[4 * i + j] = torch.tensor(row, dtype=torch.float64)
    return out


# quaternions are (x, y, z, w); R[r][c] and (q ⊗ p)[k] as bilinear forms of their components
_X, _Y, _Z, _W = range(4)
_ROTATION = _bilinear({
    (_X, _X): (1, 0, 0, 0, -1, 0, 0, 0, -1),
    (_Y, _Y): (-1, 0, 0, 0, 1, 0, 0, 0, -1),
    (_Z, _Z): (-1, 0, 0, 0, -1, 0, 0, 0, 1),
    (_W, _W): (1, 0, 0, 0, 1, 0, 0, 0, 1),
    (_X, _Y): (0, 2, 0, 2, 0, 0, 0, 0, 0),
    (_X, _Z): (0, 0, 2, 0, 0, 0, 2, 0, 0),
    (_Y, _Z): (0, 0, 0, 0, 0, 2, 0, 2, 0),
    (_W, _X): (0, 0, 0, 0, 0, -2, 0, 2, 0),
    (_W, _Y): (0, 0, 2, 0, 0, 0, -2, 0, 0),
    (_W, _Z): (0, -2, 0, 2, 0, 0, 0, 0, 0),
})
_PRODUCT = _bilinear({
    (_W, _X): (1, 0, 0, 0), (_W, _Y): (0, 1, 0, 0), (_W, _Z): (0, 0, 1, 0), (_W, _W): (0, 0, 0, 1),
    (_X, _W): (1, 0, 0, 0), (_Y, _W): (0, 1, 0, 0), (_Z, _W): (0, 0, 1, 0),
    (_X, _X): (0, 0, 0, -1), (_Y, _Y): (0, 0, 0, -1), (_Z, _Z): (0, 0, 0, -1),
    (_Y, _Z): (1, 0, 0, 0), (_Z, _Y): (-1, 0, 0, 0),
    (_Z, _X): (0, 1, 0, 0), (_X, _Z): (0, -1, 0, 0),
    (_X, _Y): (0, 0, 1, 0), (_Y, _X): (0, 0, -1, 0),
})
_LEVER = ARM / math.sqrt(2)
# squared RPMs -> (total thrust, τx, τy, τz); motors at (+x, −y), (−x, −y), (−x, +y), (+x, +y)
_MOTOR_MIX = torch.tensor(
    [
        [KF, -KF * _LEVER, -KF * _LEVER, -KM],
        [KF, -KF * _LEVER, KF * _LEVER, KM],
        [KF, KF * _LEVER, KF * _LEVER, -KM],
        [KF, KF * _LEVER, -KF * _LEVER, KM],
    ],
    dtype=torch.float64,
)


@functools.lru_cache(maxsize=None)
def _constants(dtype: torch.dtype, device: torch.device) -> tuple[torch.Tensor, ...]:
    """The rotation, product and motor matrices, inertia, gravity and gate in ``dtype`` on ``device`` (cached)."""
    exact = [torch.tensor(v, dtype=torch.float64) for v in (INERTIA, (0.0, 0.0, G), GATE_BOXES)]
    return tuple(t.to(dtype=dtype, device=device) for t in (_ROTATION, _PRODUCT, _MOTOR_MIX, *exact))


def _outer(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    return (u.unsqueeze(-1) * v.unsqueeze(-2)).flatten(-2)


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``[..., 3, 3]`` (body to world) of unit quaternions ``[..., 4]`` in x, y, z, w order."""
    return (_outer(q, q) @ _constants(q.dtype, q.device)[0]).unflatten(-1, (3, 3))


def quat_multiply(q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """The Hamilton product ``q ⊗ p`` of quaternions in x, y, z, w order."""
    return _outer(q, p) @ _constants(q.dtype, q.device)[1]


def matrix_to_rpy(rot: torch.Tensor) -> torch.Tensor:
    """Roll, pitch, yaw (``R = Rz(yaw)·Ry(pitch)·Rx(roll)``, PyBullet's convention) of rotations ``[..., 3, 3]``."""
    roll = torch.atan2(rot[..., 2, 1], rot[..., 2, 2])
    pitch = torch.asin((-rot[..., 2, 0]).clamp(-1.0, 1.0))
    yaw = torch.atan2(rot[..., 1, 0], rot[..., 0, 0])
    return torch.stack((roll, pitch, yaw), dim=-1)


def _rotation_quat(rotvec: torch.Tensor) -> torch.Tensor:
    """``exp(rotvec)`` as a quaternion: the rotation by ``|rotvec|`` about ``rotvec``."""
    angle = rotvec.norm(dim=-1, keepdim=True)
    # sin(angle/2)/angle, finite at 0
    return torch.cat((rotvec * (0.5 * torch.sinc(angle / (2 * math.pi))), torch.cos(0.5 * angle)), dim=-1)


def drone_step(observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """The exact one-step map of the drone on observations ``[..., 21]`` and normalised actions ``[..., 4]``.

    The quaternion is normalised first, so any observation has a well-defined successor.
    """
    if observation.shape[-1] != OBS_DIM or action.shape[-1] != ACTION_DIM:
        raise ValueError(
            f"expected observations [..., {OBS_DIM}] and actions [..., {ACTION_DIM}], "
            f"got {tuple(observation.shape)} and {tuple(action.shape)}"
        )
    _, _, motor_mix, inertia, gravity, _ = _constants(observation.dtype, observation.device)
    pos, vel = observation[..., POS], observation[..., VEL]
    quat = observation[..., QUAT]
    quat = quat / quat.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    rot = quat_to_matrix(quat)
    omega = (observation[..., ANG_VEL].unsqueeze(-2) @ rot).squeeze(-2)  # world → body: Rᵀω
    applied = action.clamp(-1.0, 1.0)
    wrench = rpm_from_action(applied).square() @ motor_mix
    accel = rot[..., :, 2] * (wrench[..., :1] / MASS) - gravity
    vel = vel + DT * accel
    pos = pos + DT * vel
    momentum = inertia * omega + DT * wrench[..., 1:]
    turn = _rotation_quat(DT * momentum / inertia)
    quat = quat_multiply(quat, turn)
    quat = quat / quat.norm(dim=-1, keepdim=True)
    # the body-frame momentum seen from the turned body: R_turnᵀ·L
    omega = (momentum.unsqueeze(-2) @ quat_to_matrix(turn)).squeeze(-2) / inertia
    landed = pos[..., 2:3] < GROUND_Z
    if bool(landed.any()):
        pos = torch.cat((pos[..., :2], pos[..., 2:3].clamp(min=GROUND_Z)), dim=-1)
        vel = vel.masked_fill(landed, 0.0)
        omega = omega.masked_fill(landed, 0.0)
    rot = quat_to_matrix(quat)
    ang_vel = (rot @ omega.unsqueeze(-1)).squeeze(-1)
    phase = observation[..., PHASE] + 1.0 / EPISODE_STEPS
    return torch.cat((pos, quat, matrix_to_rpy(rot), vel, ang_vel, applied, phase), dim=-1)


def target_position(course: Course, params: torch.Tensor, phase: torch.Tensor) -> torch.Tensor:
    """The target ``[..., 3]`` at episode fraction ``phase [..., 1]`` for the episode's ``params [..., 7]``."""
    start, goal, radius = params[..., 0:3], params[..., 3:6], params[..., 6:7]
    if course.kind == "line":
        return start + (goal - start) * (phase / course.reach_fraction).clamp(max=1.0)
    angle = 2 * math.pi * course.turns * phase
    offset = torch.cat(
        (radius * (1 - torch.cos(angle)), radius * torch.sin(angle), torch.full_like(radius, course.climb)), dim=-1
    )
    return start + offset


def gate_collision(position: torch.Tensor) -> torch.Tensor:
    """Whether the drone (an upright cylinder, r = 0.06 m, 0.025 m tall) at ``position [..., 3]`` touches the gate."""
    boxes = _constants(position.dtype, position.device)[-1]
    rel = position.unsqueeze(-2) - boxes[:, :3]
    half = boxes[:, 3:]
    outside = (rel.abs() - half).clamp(min=0.0)
    near_xy = outside[..., 0] ** 2 + outside[..., 1] ** 2 <= COLLISION_RADIUS**2
    near_z = outside[..., 2] <= COLLISION_HALF_HEIGHT
    return (near_xy & near_z).any(-1)


class DroneEnv(EnvBase):
    """``num_envs`` quadrotors flying ``course`` in one tensor op: a batch-locked TorchRL env.

    A tensordict entry ``applied_action`` next to ``action`` is executed instead of it (the expert's execution
    noise during demonstrations: the rollout then records the clean ``action`` as the label). The env never
    truncates; :func:`make_drone_env` adds the 4800-step limit. With ``observe_progress=False`` the observation
    leaves out the episode progress τ (20 values, as in the release); ``state`` always holds all 21.
    """

    batch_locked = True

    def __init__(
        self,
        num_envs: int = 1,
        course: Course = COURSES["hover"],
        *,
        seed: int | None = None,
        device: str | torch.device = "cpu",
        observe_progress: bool = True,
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.course = course
        self.obs_dim = OBS_DIM if observe_progress else OBS_DIM_WITHOUT_PROGRESS
        n = num_envs
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, self.obs_dim), dtype=torch.float32, device=device),
            state=Unbounded(shape=(n, OBS_DIM), dtype=torch.float32, device=device),
            target=Unbounded(shape=(n, 3), dtype=torch.float32, device=device),
            course=Unbounded(shape=(n, COURSE_DIM), dtype=torch.float32, device=device),
            shape=(n,),
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(n, ACTION_DIM), dtype=torch.float32, device=device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=device)
        self.rng = torch.Generator(device=device)
        self._set_seed(seed)

    def true_dynamics(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The exact next observation for a batch of observations and actions."""
        return drone_step(observation, action)

    def _set_seed(self, seed: int | None) -> None:
        self.rng.manual_seed(int(seed) if seed is not None else random.SystemRandom().getrandbits(63))

    def _noise(self, *shape: int) -> torch.Tensor:
        return torch.randn(*self.batch_size, *shape, generator=self.rng, device=self.device)

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        pos = torch.tensor(INIT_POSITION, device=self.device) + POSITION_NOISE * self._noise(3)
        vel = VELOCITY_NOISE * self._noise(3)
        ang_vel = VELOCITY_NOISE * self._noise(3)
        goal = torch.tensor(self.course.goal, device=self.device) + COURSE_NOISE * self._noise(3)
        radius = self.course.radius + COURSE_NOISE * self._noise(1)
        quat = torch.tensor((0.0, 0.0, 0.0, 1.0), device=self.device).expand(n, 4)
        zeros = torch.zeros(n, 3 + ACTION_DIM + 1, device=self.device)
        obs = torch.cat((pos, quat, zeros[:, :3], vel, ang_vel, zeros[:, 3:]), dim=-1)
        course = torch.cat((pos, goal, radius), dim=-1)
        target = target_position(self.course, course, obs[:, PHASE])
        return TensorDict(
            {"observation": obs[:, :self.obs_dim].clone(), "state": obs, "target": target, "course": course},
            batch_size=self.batch_size,
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("applied_action", None)
        if action is None:
            action = tensordict.get("action")
        course = tensordict.get("course")
        nxt = drone_step(tensordict.get("state"), action)
        target = target_position(self.course, course, nxt[:, PHASE])
        reward = -((target - nxt[:, POS]) ** 2).sum(-1, keepdim=True)
        if self.course.gate:
            terminated = gate_collision(nxt[:, POS]).unsqueeze(-1)
        else:
            terminated = torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            {
                "observation": nxt[:, :self.obs_dim].clone(),
                "state": nxt,
                "target": target,
                "course": course.clone(),
                "reward": reward,
                "done": terminated,
                "terminated": terminated.clone(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )


def make_drone_env(
    task: str, num_envs: int = 1, seed: int = 0, *, max_steps: int = EPISODE_STEPS, observe_progress: bool = True
) -> TransformedEnv:
    """A seeded batch of drones flying ``task`` (``hover``, ``circle`` or ``flythrough``) for 20 s episodes."""
    if task not in COURSES:
        raise ValueError(f"task must be one of {sorted(COURSES)}, got {task!r}")
    return TransformedEnv(DroneEnv(num_envs, COURSES[task], seed=seed, observe_progress=observe_progress),
                          StepCounter(max_steps=max_steps))


def drone_step_without_progress(observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """:func:`drone_step` on observations without the progress τ ``[..., 20]``: τ steers no part of the motion."""
    if observation.shape[-1] != OBS_DIM_WITHOUT_PROGRESS:
        raise ValueError(f"expected observations [..., {OBS_DIM_WITHOUT_PROGRESS}], got {tuple(observation.shape)}")
    progress = observation.new_zeros(*observation.shape[:-1], 1)
    return drone_step(torch.cat((observation, progress), -1), action)[..., :OBS_DIM_WITHOUT_PROGRESS]
