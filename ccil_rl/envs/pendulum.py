"""Batched pure-torch pendulum swing-up (appendix D.1), with an optional wall (the discontinuous task).

The state is ``[sin θ, cos θ, θ̇]`` with θ = 0 hanging down and the goal θ = π upright. The continuous-time
dynamics ``d/dt [sin θ, cos θ, θ̇] = [θ̇ cos θ, −θ̇ sin θ, −(g/l) sin θ + a]`` are integrated with one RK4 step
of dt = 0.02 on that 3-d state, as the appendix specifies. Torque is clamped to [−3, 3].

The discontinuous variant places a wall at angle ``wall_angle``: when a step would carry the pendulum
through it, the instant of impact is found by bisection, the angular velocity is reversed there and the
rest of the step is integrated from the wall. No trajectory ever passes through the wall.
"""
from __future__ import annotations

import math
import random

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase, StepCounter, TransformedEnv

GRAVITY = 9.81
LENGTH = 1.0
DT = 0.02
MAX_TORQUE = 3.0
EPISODE_STEPS = 500
DEFAULT_WALL_ANGLE = math.pi / 6
_BISECTION_STEPS = 30


def _derivative(state: torch.Tensor, torque: torch.Tensor) -> torch.Tensor:
    sin, cos, omega = state.unbind(-1)
    return torch.stack((omega * cos, -omega * sin, -(GRAVITY / LENGTH) * sin + torque), dim=-1)


def rk4_step(state: torch.Tensor, torque: torch.Tensor, h: torch.Tensor | float) -> torch.Tensor:
    """One RK4 step of size ``h`` (a float or a per-sample tensor broadcastable to ``state[..., :1]``)."""
    k1 = _derivative(state, torque)
    k2 = _derivative(state + 0.5 * h * k1, torque)
    k3 = _derivative(state + 0.5 * h * k2, torque)
    k4 = _derivative(state + h * k3, torque)
    return state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def angle(state: torch.Tensor) -> torch.Tensor:
    """θ in [0, 2π) from ``[sin θ, cos θ, θ̇]``."""
    return torch.remainder(torch.atan2(state[..., 0], state[..., 1]), 2 * math.pi)


def _offset_from_wall(state: torch.Tensor, wall_angle: float) -> torch.Tensor:
    """Signed angle from the wall, wrapped to (−π, π]."""
    theta = torch.atan2(state[..., 0], state[..., 1])
    return torch.remainder(theta - wall_angle + math.pi, 2 * math.pi) - math.pi


def _crossed(side: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
    """Whether a state now at ``offset`` is on the other side of the wall than ``side`` (±1)."""
    return (torch.sign(offset) == -side) & (offset.abs() < math.pi / 2)


def pendulum_step(
    state: torch.Tensor, torque: torch.Tensor, wall_angle: float | None = None
) -> torch.Tensor:
    """The exact one-step map of the pendulum (with the wall if ``wall_angle`` is given), batched.

    ``state`` is ``[..., 3]``, ``torque`` is ``[..., 1]`` or ``[...]``; the torque is clamped to [−3, 3].
    """
    torque = torque.reshape(state.shape[:-1]).clamp(-MAX_TORQUE, MAX_TORQUE)
    nxt = rk4_step(state, torque, DT)
    if wall_angle is None:
        return nxt
    offset0 = _offset_from_wall(state, wall_angle)
    # the side the pendulum is on; a pendulum resting on the wall belongs to the side it moves towards
    side = torch.where(offset0 != 0, torch.sign(offset0), torch.sign(state[..., 2]))
    mid = rk4_step(state, torque, 0.5 * DT)
    hit = _crossed(side, _offset_from_wall(nxt, wall_angle)) | _crossed(
        side, _offset_from_wall(mid, wall_angle)
    )
    if not bool(hit.any()):
        return nxt
    s0, u0, side0 = state[hit], torque[hit], side[hit]
    # bisection for the impact time: lo stays on the original side, hi is past the wall
    lo = torch.zeros(s0.shape[:-1], dtype=s0.dtype, device=s0.device)
    hi = torch.where(
        _crossed(side0, _offset_from_wall(mid[hit], wall_angle)),
        torch.full_like(lo, 0.5 * DT),
        torch.full_like(lo, DT),
    )
    for _ in range(_BISECTION_STEPS):
        t = 0.5 * (lo + hi)
        past = _crossed(side0, _offset_from_wall(rk4_step(s0, u0, t[..., None]), wall_angle))
        hi = torch.where(past, t, hi)
        lo = torch.where(past, lo, t)
    at_wall = rk4_step(s0, u0, lo[..., None])
    reflected = torch.cat((at_wall[..., :2], -at_wall[..., 2:]), dim=-1)
    after = rk4_step(reflected, u0, (DT - lo)[..., None])
    # a slow pendulum can fall back into the wall within the rest of the step: it then stops at the wall
    again = _crossed(side0, _offset_from_wall(after, wall_angle))
    resting = torch.cat((at_wall[..., :2], torch.zeros_like(at_wall[..., 2:])), dim=-1)
    after = torch.where(again[..., None], resting, after)
    nxt = nxt.clone()
    nxt[hit] = after
    return nxt


def pendulum_reward(state: torch.Tensor, torque: torch.Tensor) -> torch.Tensor:
    """``−½‖(θ − π, θ̇)‖² − ½a²`` of the pre-step state, θ in [0, 2π); shape ``[..., 1]``."""
    torque = torque.reshape(state.shape[:-1]).clamp(-MAX_TORQUE, MAX_TORQUE)
    theta = angle(state)
    cost = 0.5 * ((theta - math.pi) ** 2 + state[..., 2] ** 2) + 0.5 * torque**2
    return (-cost).unsqueeze(-1)


def is_upright(observation: torch.Tensor, tolerance: float = 0.1) -> torch.Tensor:
    """Success criterion: ``|θ − π| < tolerance``."""
    return (angle(observation) - math.pi).abs() < tolerance


class PendulumSwingupEnv(EnvBase):
    """Many pendulums in one tensor op: a batch-locked TorchRL env of ``num_envs`` pendulums.

    Args:
        num_envs: number of pendulums simulated together.
        wall_angle: angle of the wall that reverses the velocity (None: no wall).
        seed: seed of the reset distribution θ ~ U(−1, 1), θ̇ ~ U(−0.5, 0.5).

    The observation is the state ``[sin θ, cos θ, θ̇]``; the env also emits it as ``state``, which is what it
    integrates, so a transform that perturbs ``observation`` changes what the policy sees, not the physics.
    The env never terminates; :func:`make_pendulum_env` adds the 500-step truncation.
    """

    batch_locked = True

    def __init__(
        self,
        num_envs: int = 1,
        *,
        wall_angle: float | None = None,
        seed: int | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.wall_angle = wall_angle
        n = num_envs
        # the physical state travels under its own key, so observation transforms (noise) never alter it
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, 3), dtype=torch.float32, device=device),
            state=Unbounded(shape=(n, 3), dtype=torch.float32, device=device),
            shape=(n,),
        )
        self.action_spec = Bounded(-MAX_TORQUE, MAX_TORQUE, shape=(n, 1), dtype=torch.float32, device=device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=device)
        self.rng = torch.Generator(device=device)
        self._set_seed(seed)

    def true_dynamics(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The exact next observation for a batch of observations and actions."""
        return pendulum_step(observation, action, self.wall_angle)

    def _set_seed(self, seed: int | None) -> None:
        # an unseeded env draws its seed from the OS, leaving torch's global generator alone
        self.rng.manual_seed(int(seed) if seed is not None else random.SystemRandom().getrandbits(63))

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        n = self.batch_size
        theta = torch.rand(n, generator=self.rng, device=self.device) * 2 - 1
        omega = torch.rand(n, generator=self.rng, device=self.device) - 0.5
        obs = torch.stack((theta.sin(), theta.cos(), omega), dim=-1)
        return TensorDict({"observation": obs, "state": obs.clone()}, batch_size=n, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        state = tensordict.get("state")
        action = tensordict.get("action")
        reward = pendulum_reward(state, action)
        nxt = self.true_dynamics(state, action)
        done = torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            {"observation": nxt, "state": nxt.clone(), "reward": reward, "done": done, "terminated": done.clone()},
            batch_size=self.batch_size,
            device=self.device,
        )


def make_pendulum_env(
    num_envs: int = 1,
    seed: int = 0,
    *,
    discontinuous: bool = False,
    wall_angle: float = DEFAULT_WALL_ANGLE,
    max_steps: int = EPISODE_STEPS,
) -> TransformedEnv:
    """A seeded batch of pendulums with 500-step episodes (``truncated`` at the last step)."""
    base = PendulumSwingupEnv(num_envs, wall_angle=wall_angle if discontinuous else None, seed=seed)
    return TransformedEnv(base, StepCounter(max_steps=max_steps))
