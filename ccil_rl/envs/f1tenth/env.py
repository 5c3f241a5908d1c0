"""The F1TENTH env: the car on the track (collisions, control step, observation, reward) as a TorchRL env.

**State and observation.** The env integrates the vehicle state ``state = [x, y, δ, v, ψ, ψ̇, β]`` (position
of the centre of the car, steering angle, speed, yaw, yaw rate, slip angle). The policy sees the release's
62 values ``observation = [v_x, 60 LiDAR ranges, collision flag]``, with ``v_x = v·cos β``. The observation
is a function of the state and the track (:meth:`F1TenthEnv.observe`), but not the other way round: the scan
does not pin down δ, ψ̇ or β, so there is no exact one-step map in observation space.
:meth:`F1TenthEnv.true_dynamics` is the exact one-step map of the *state*; ``observe(true_dynamics(s, a))``
is the env's next observation.

**Collisions.** The car's 0.58 m × 0.31 m rectangle is checked against the grid after every physics step; a
car that touches a wall is frozen there (keeping its impact speed, so the release's ``−5·|v|·collision``
term applies) and the episode terminates. The release also ends an episode after two laps; the default
track is 97 m long, so two laps are farther than 800 steps at the expert's 4 m/s, and that end is omitted.
"""
from __future__ import annotations

import math
import random
from functools import lru_cache

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase, StepCounter, TransformedEnv

from ccil_rl.envs.f1tenth.lidar import NUM_BEAMS, GridMap, scan
from ccil_rl.envs.f1tenth.track import DEFAULT_TRACK, make_track
from ccil_rl.envs.f1tenth.vehicle import (A_MAX, ACTION_REPEAT, CAR_LENGTH, CAR_WIDTH, PHYSICS_DT, STATE_DIM, STEER_MAX,
                                          STEER_MIN, V_MAX, V_MIN, clip_action, physics_step, wrap_yaw)

EPISODE_STEPS = 800
OBS_DIM = NUM_BEAMS + 2
_HALF_DIAGONAL = math.hypot(CAR_LENGTH, CAR_WIDTH) / 2

HEADING_NOISE = math.radians(15.0)
LATERAL_OFFSET = 0.2  # share of the half width


def car_outline(resolution: float) -> torch.Tensor:
    """Points ``[P, 2]`` along the car's rectangle (car frame), no farther apart than ``resolution``."""
    hl, hw = CAR_LENGTH / 2, CAR_WIDTH / 2
    xs = torch.linspace(-hl, hl, int(math.ceil(CAR_LENGTH / resolution)) + 1)
    ys = torch.linspace(-hw, hw, int(math.ceil(CAR_WIDTH / resolution)) + 1)[1:-1]
    return torch.cat((
        torch.stack((xs, torch.full_like(xs, hw)), -1), torch.stack((xs, torch.full_like(xs, -hw)), -1),
        torch.stack((torch.full_like(ys, hl), ys), -1), torch.stack((torch.full_like(ys, -hl), ys), -1),
    ))


@lru_cache(maxsize=8)
def _outline_complex(resolution: float) -> torch.Tensor:
    return torch.view_as_complex(car_outline(resolution).contiguous())


def in_collision(state: torch.Tensor, grid: GridMap) -> torch.Tensor:
    """Whether the car's rectangle touches a wall cell, ``[...]`` bool."""
    yaw = state[..., 4:5]
    rotation = torch.polar(torch.ones_like(yaw), yaw)
    outline = _outline_complex(grid.resolution).to(rotation)
    points = torch.view_as_real(rotation * outline) + state[..., None, 0:2]
    return grid.is_wall(points).any(-1)


def control_step(state: torch.Tensor, action: torch.Tensor, grid: GridMap) -> tuple[torch.Tensor, torch.Tensor]:
    """Hold ``action`` for 5 physics steps; a car freezes at the first step that touches a wall.

    Returns the next state (yaw wrapped to [0, 2π)) and whether the car is in collision.
    """
    action = clip_action(action)
    if not bool(_may_touch_wall(state, grid).any()):
        for _ in range(ACTION_REPEAT):
            state = physics_step(state, action)
        return wrap_yaw(state), torch.zeros(state.shape[:-1], dtype=torch.bool, device=state.device)
    collided = in_collision(state, grid)
    for _ in range(ACTION_REPEAT):
        state = torch.where(collided.unsqueeze(-1), state, physics_step(state, action))
        collided = collided | in_collision(state, grid)
    return wrap_yaw(state), collided


def _may_touch_wall(state: torch.Tensor, grid: GridMap) -> torch.Tensor:
    """False where no wall can reach the car within one control step: the clearance at its centre exceeds
    its half diagonal, how far it can travel in 0.05 s and the grid's quantisation (clearance is 1-Lipschitz)."""
    clearance = grid.lookup(state[..., 0:2]) * grid.resolution
    reach = _HALF_DIAGONAL + (state[..., 3].abs() + A_MAX * PHYSICS_DT * ACTION_REPEAT) * PHYSICS_DT * ACTION_REPEAT
    return clearance <= reach + 2 * grid.resolution


def observe(state: torch.Tensor, grid: GridMap, collided: torch.Tensor | None = None) -> torch.Tensor:
    """``[v_x, 60 ranges, collision flag]`` of a state, ``[..., 62]``."""
    if collided is None:
        collided = in_collision(state, grid)
    v_x = state[..., 3:4] * state[..., 6:7].cos()
    return torch.cat((v_x, scan(state, grid), collided.unsqueeze(-1).to(state.dtype)), dim=-1)


def f1tenth_reward(
    state: torch.Tensor, action: torch.Tensor, next_state: torch.Tensor, collided: torch.Tensor
) -> torch.Tensor:
    """The release's reward ``v_x − 5|v|·collision − 0.05 v_x²|tan δ| − 0.5|v_y| − 0.1|δ − δ_prev|``.

    Shape ``[..., 1]``. Velocities are of the next state (``v_x = v cos β``, ``v_y = v sin β``); δ is the
    commanded steering angle and δ_prev the car's steering angle when the action was issued.
    """
    steer = clip_action(action)[..., 0]
    v, beta = next_state[..., 3], next_state[..., 6]
    v_x, v_y = v * beta.cos(), v * beta.sin()
    reward = (
        v_x
        - 5.0 * v.abs() * collided.to(v.dtype)
        - 0.05 * v_x**2 * steer.tan().abs()
        - 0.5 * v_y.abs()
        - 0.1 * (steer - state[..., 2]).abs()
    )
    return reward.unsqueeze(-1)


class F1TenthEnv(EnvBase):
    """A batch of F1TENTH cars on one track: a batch-locked TorchRL env.

    Args:
        num_envs: number of cars simulated together (they do not interact).
        track: name of the track (:data:`TRACK_SHAPES`).
        seed: seed of the start distribution: a random centreline point, heading ±15° off the centreline,
            lateral offset up to ±20% of the half width, at rest.

    Emits ``observation`` (62 values, what a policy sees) and ``state`` (7 values, what the env integrates
    and what the pure-pursuit expert reads). A collision terminates the episode; :func:`make_f1tenth_env`
    adds the 800-step truncation. The env runs on the CPU, where the track is rasterised.
    """

    batch_locked = True

    def __init__(
        self,
        num_envs: int = 1,
        *,
        track: str = DEFAULT_TRACK,
        seed: int | None = None,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs: expected at least one car, got {num_envs}")
        device = torch.device("cpu")
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.track = make_track(track)
        n = num_envs
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, OBS_DIM), dtype=torch.float32, device=device),
            state=Unbounded(shape=(n, STATE_DIM), dtype=torch.float32, device=device),
            shape=(n,),
        )
        low = torch.tensor([STEER_MIN, V_MIN]).expand(n, 2)
        high = torch.tensor([STEER_MAX, V_MAX]).expand(n, 2)
        self.action_spec = Bounded(low, high, shape=(n, 2), dtype=torch.float32, device=device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=device)
        self.rng = torch.Generator(device=device)
        self._set_seed(seed)

    @property
    def grid(self) -> GridMap:
        return self.track.grid

    def true_dynamics(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The exact next vehicle state ``[..., 7]`` after one 20 Hz control step (state space, not observation)."""
        return control_step(state, action, self.grid)[0]

    def observe(self, state: torch.Tensor) -> torch.Tensor:
        """The 62-value observation of a batch of states."""
        return observe(state, self.grid)

    def start_states(self, n: int) -> torch.Tensor:
        """``n`` draws of the start distribution, ``[n, 7]``."""
        track = self.track
        g = self.rng
        idx = torch.randint(track.centreline.shape[0], (n,), generator=g, device=self.device)
        heading = track.heading[idx] + (torch.rand(n, generator=g, device=self.device) * 2 - 1) * HEADING_NOISE
        offset = (torch.rand(n, generator=g, device=self.device) * 2 - 1) * LATERAL_OFFSET * track.half_width
        normal = track.heading[idx] + math.pi / 2
        xy = track.centreline[idx] + offset.unsqueeze(-1) * torch.stack((normal.cos(), normal.sin()), dim=-1)
        state = torch.zeros(n, STATE_DIM, device=self.device)
        state[:, :2] = xy
        state[:, 4] = torch.remainder(heading, 2 * math.pi)
        return state

    def _set_seed(self, seed: int | None) -> None:
        self.rng.manual_seed(int(seed) if seed is not None else random.SystemRandom().getrandbits(63))

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        state = self.start_states(n)
        mask = tensordict.get("_reset", None) if tensordict is not None else None
        if mask is None or bool(mask.all()):
            observation = self.observe(state)
        else:
            # TorchRL keeps the rows that are not reset, so only the reset ones are scanned
            rows = mask.reshape(n).nonzero().squeeze(-1)
            observation = torch.zeros(n, OBS_DIM, device=self.device)
            if rows.numel():
                observation[rows] = self.observe(state[rows])
        return TensorDict({"observation": observation, "state": state}, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        state = tensordict.get("state")
        action = tensordict.get("action")
        nxt, collided = control_step(state, action, self.grid)
        done = collided.unsqueeze(-1)
        return TensorDict(
            {
                "observation": observe(nxt, self.grid, collided),
                "state": nxt,
                "reward": f1tenth_reward(state, action, nxt, collided),
                "done": done,
                "terminated": done.clone(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )


def make_f1tenth_env(
    num_envs: int = 1, seed: int = 0, *, track: str = DEFAULT_TRACK, max_steps: int = EPISODE_STEPS
) -> TransformedEnv:
    """A seeded batch of cars with 800-step episodes (``truncated`` at the last step)."""
    return TransformedEnv(F1TenthEnv(num_envs, track=track, seed=seed), StepCounter(max_steps=max_steps))
