"""Batched pure-torch F1TENTH racing: single-track vehicle, occupancy-grid track, ray-cast LiDAR.

The car follows f1tenth_gym: the CommonRoad single-track ("ST") model with f1tenth_gym's default parameters,
integrated by RK4 at 100 Hz; a low-level controller turns the policy's ``[steering angle, speed]`` into
steering velocity and acceleration, constrained at the start of each physics step and held over it; each
action is held for 5 physics steps (20 Hz control, as the release's wrapper). The ST yaw and slip equations
divide by the speed: at f1tenth_gym's 0.1 m/s switch, RK4 at 0.01 s is unstable up to about 0.4 m/s, and in
reverse those modes grow without bound, so the kinematic model is used below 0.5 m/s and in reverse (the
switch later f1tenth_gym versions use).

**State and observation.** The env integrates the vehicle state ``state = [x, y, δ, v, ψ, ψ̇, β]`` (position
of the centre of the car, steering angle, speed, yaw, yaw rate, slip angle). The policy sees the release's
62 values ``observation = [v_x, 60 LiDAR ranges, collision flag]``, with ``v_x = v·cos β``. The observation
is a function of the state and the track (:meth:`F1TenthEnv.observe`), but not the other way round: the scan
does not pin down δ, ψ̇ or β, so there is no exact one-step map in observation space.
:meth:`F1TenthEnv.true_dynamics` is the exact one-step map of the *state*; ``observe(true_dynamics(s, a))``
is the env's next observation.

**Track.** A closed loop defined in closed form (:data:`TRACK_SHAPES`), rasterised at 0.05 m per cell into
an occupancy grid (everything farther than the half width from the centreline is wall) with a distance field
for the LiDAR, which sphere-traces each beam on it like f1tenth_gym's scan simulator (1080 beams over 4.7
rad, max range 30 m, of which every 18th is kept: 60 beams; noise-free).

**Collisions.** The car's 0.58 m × 0.31 m rectangle is checked against the grid after every physics step; a
car that touches a wall is frozen there (keeping its impact speed, so the release's ``−5·|v|·collision``
term applies) and the episode terminates. The release also ends an episode after two laps; the default
track is 97 m long, so two laps are farther than 800 steps at the expert's 4 m/s, and that end is omitted.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass
from functools import lru_cache

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase, StepCounter, TransformedEnv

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
_HALF_DIAGONAL = math.hypot(CAR_LENGTH, CAR_WIDTH) / 2
GRAVITY = 9.81
KINEMATIC_BELOW = 0.5  # m/s; reversing is kinematic too (see the module docstring)

PHYSICS_DT = 0.01
ACTION_REPEAT = 5
EPISODE_STEPS = 800

# LiDAR: f1tenth_gym's 1080 beams over 4.7 rad, every 18th kept
LIDAR_FOV = 4.7
LIDAR_FULL_BEAMS = 1080
LIDAR_STRIDE = 18
NUM_BEAMS = LIDAR_FULL_BEAMS // LIDAR_STRIDE
MAX_RANGE = 30.0
OBS_DIM = NUM_BEAMS + 2
STATE_DIM = 7

RESOLUTION = 0.05
_MAX_MARCH = 400  # sphere-tracing iterations; a beam advances at least one cell per iteration
_CHECK_EVERY = 4
_COMPACT_FROM = 2048  # beams; smaller batches are bound by per-call overhead, not by finished beams

HEADING_NOISE = math.radians(15.0)
LATERAL_OFFSET = 0.2  # share of the half width


# --------------------------------------------------------------------------------------- vehicle model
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


# ----------------------------------------------------------------------------------------- grid maps
class GridMap:
    """An occupancy grid with its distance field, in cells, for lookups, ray casting and collisions.

    ``distance`` is ``[H, W]``: 0 on wall cells, else the clearance to the nearest wall in cells (at least 1).
    Cell ``(i, j)`` covers ``x ∈ origin_x + [j, j+1)·resolution``, ``y ∈ origin_y + [i, i+1)·resolution``;
    everything off the grid is wall. Lookups go through ``grid_sample`` (nearest cell) on coordinates
    normalised to the grid's [−1, 1] square, one kernel per lookup.
    """

    def __init__(self, distance: torch.Tensor, origin: tuple[float, float], resolution: float) -> None:
        if distance.ndim != 2:
            raise ValueError(f"distance: expected a [H, W] grid, got shape {tuple(distance.shape)}")
        self.distance = distance.float().contiguous()
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)
        h, w = distance.shape
        self._image = self.distance[None, None]
        self._cells_per_unit = torch.tensor((w / 2.0, h / 2.0))  # normalised units -> cells
        self._scale = 1.0 / (self.resolution * self._cells_per_unit)  # metres -> normalised units
        self._offset = -1.0 - torch.tensor(self.origin) * self._scale

    @classmethod
    def from_clearance(cls, clearance: torch.Tensor, origin: tuple[float, float], resolution: float) -> GridMap:
        """Build from per-cell clearance in metres (≤ 0: wall); the grid's border must be wall."""
        if clearance.ndim != 2:
            raise ValueError(f"clearance: expected a [H, W] grid, got shape {tuple(clearance.shape)}")
        cells = (clearance / resolution).float()
        distance = torch.where(cells > 0, cells.clamp(min=1.0), torch.zeros_like(cells))
        border = torch.cat((distance[0], distance[-1], distance[:, 0], distance[:, -1]))
        if (border > 0).any():
            raise ValueError("clearance: the grid's border must be wall, so that every beam ends inside it")
        return cls(distance, origin, resolution)

    @property
    def occupancy(self) -> torch.Tensor:
        """``[H, W]`` bool, True on wall cells."""
        return self.distance == 0

    def normalise(self, xy: torch.Tensor) -> torch.Tensor:
        """Positions ``[..., 2]`` in metres -> the grid's normalised coordinates (the grid spans [−1, 1])."""
        return torch.addcmul(self._offset.to(xy), xy, self._scale.to(xy))

    def sample(self, image: torch.Tensor, normalised: torch.Tensor) -> torch.Tensor:
        """Nearest-cell values of ``image [1, 1, H, W]`` at normalised positions ``[..., 2]`` (0 off the grid)."""
        points = normalised.reshape(1, -1, 1, 2)
        values = torch.nn.functional.grid_sample(
            image, points, mode="nearest", padding_mode="zeros", align_corners=False
        )
        return values.reshape(normalised.shape[:-1])

    def lookup(self, xy: torch.Tensor) -> torch.Tensor:
        """The distance field (cells) at positions ``[..., 2]``."""
        return self.sample(self._image, self.normalise(xy))

    def is_wall(self, xy: torch.Tensor) -> torch.Tensor:
        """Whether each position ``[..., 2]`` lies in a wall cell (off the grid counts as wall)."""
        return self.lookup(xy) == 0

    def cast(self, xy: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
        """Ranges (m, ≤ 30) of beams from ``xy [..., 2]`` at world angles ``angle [...]``, by sphere tracing.

        A beam steps by the distance field of the cell it is in (at least one cell) until it stands in a
        wall cell (off the grid is wall, so every beam ends) and then stays put. Large batches set finished
        beams aside every few steps, which changes the cost but not the result.
        """
        shape = angle.shape
        start = self.normalise(xy.reshape(1, 1, -1, 2))
        flat_angle = angle.reshape(1, 1, -1)
        cells_per_unit = self._cells_per_unit.to(start)
        direction = torch.stack((flat_angle.cos(), flat_angle.sin()), dim=-1) / cells_per_unit
        compact = start.shape[2] >= _COMPACT_FROM
        pos = start
        end = torch.empty_like(start)
        live = torch.arange(start.shape[2], device=start.device)
        for it in range(1, _MAX_MARCH + 1):
            step = torch.nn.functional.grid_sample(
                self._image, pos, mode="nearest", padding_mode="zeros", align_corners=False
            )
            pos = pos.addcmul(step.mT, direction)
            if it % _CHECK_EVERY and it != _MAX_MARCH:
                continue
            if not compact:
                if not bool(step.any()):
                    break
                continue
            finished = step.reshape(-1) == 0
            if bool(finished.any()):
                done = finished.nonzero().squeeze(-1)
                end.index_copy_(2, live.index_select(0, done), pos.index_select(2, done))
                keep = (~finished).nonzero().squeeze(-1)
                if keep.numel() == 0:
                    break
                live = live.index_select(0, keep)
                pos, direction = pos.index_select(2, keep), direction.index_select(2, keep)
        if compact:
            if live.numel() and it == _MAX_MARCH:
                end.index_copy_(2, live, pos)
        else:
            end = pos
        ranges = ((end - start) * cells_per_unit).norm(dim=-1) * self.resolution
        return torch.nan_to_num(ranges, nan=0.0).clamp(max=MAX_RANGE).reshape(shape)


# --------------------------------------------------------------------------------------------- tracks
@dataclass(frozen=True)
class TrackShape:
    """A closed centreline in polar form ``r(φ) = radius·(1 + Σ a_k cos(kφ + p_k))``, driven counter-clockwise."""

    radius: float
    harmonics: tuple[tuple[int, float, float], ...]
    half_width: float


TRACK_SHAPES: dict[str, TrackShape] = {
    # 97 m long, 2 m wide, tightest bend of radius 3.0 m, left and right turns
    "ccil_loop": TrackShape(14.0, ((2, 0.20, 0.0), (3, 0.15, 0.7), (5, 0.06, 2.0)), 1.0),
}
DEFAULT_TRACK = "ccil_loop"


@dataclass(frozen=True)
class Track:
    """A rasterised track: its grid, its centreline (evenly spaced) and each cell's nearest centreline point."""

    name: str
    grid: GridMap
    centreline: torch.Tensor  # [N, 2]
    heading: torch.Tensor  # [N], tangent direction of travel
    spacing: float
    half_width: float
    nearest: torch.Tensor  # [1, 1, H, W] index of the nearest centreline point (−1 far off the track), as floats

    @property
    def length(self) -> float:
        return self.spacing * self.centreline.shape[0]

    def nearest_index(self, xy: torch.Tensor) -> torch.Tensor:
        """Index of the centreline point nearest to each position ``[..., 2]`` (on the track or by its walls)."""
        return self.grid.sample(self.nearest, self.grid.normalise(xy)).long().clamp(min=0)


def _centreline(shape: TrackShape, spacing: float) -> torch.Tensor:
    phi = torch.linspace(0.0, 2 * math.pi, 200_001, dtype=torch.float64)
    r = torch.ones_like(phi)
    for k, amplitude, phase in shape.harmonics:
        r = r + amplitude * torch.cos(k * phi + phase)
    points = torch.stack((shape.radius * r * phi.cos(), shape.radius * r * phi.sin()), dim=-1)
    arc = torch.cat((torch.zeros(1, dtype=torch.float64), (points[1:] - points[:-1]).norm(dim=-1).cumsum(0)))
    n = int(round(float(arc[-1]) / spacing))
    s = torch.arange(n, dtype=torch.float64) * (float(arc[-1]) / n)
    j = torch.searchsorted(arc, s, right=True).clamp(1, len(arc) - 1)
    t = ((s - arc[j - 1]) / (arc[j] - arc[j - 1])).unsqueeze(-1)
    return points[j - 1] + t * (points[j] - points[j - 1])


@lru_cache(maxsize=4)
def make_track(name: str = DEFAULT_TRACK) -> Track:
    """The named track, rasterised (cached: built once per process)."""
    if name not in TRACK_SHAPES:
        raise ValueError(f"track: unknown track '{name}'; known tracks: {', '.join(sorted(TRACK_SHAPES))}")
    shape = TRACK_SHAPES[name]
    res = RESOLUTION
    points = _centreline(shape, res)
    spacing = float((torch.roll(points, -1, 0) - points).norm(dim=-1).mean())
    margin = shape.half_width + 1.0
    low = points.min(0).values - margin
    high = points.max(0).values + margin
    w, h = (int(math.ceil(float(v))) for v in (high - low) / res)
    # nearest centreline point of every cell within reach, as one int64 key: quantised distance, then index
    reach = int(math.ceil((shape.half_width + 0.4) / res))
    offsets = torch.arange(-reach, reach + 1)
    oy, ox = torch.meshgrid(offsets, offsets, indexing="ij")
    window = torch.stack((ox.reshape(-1), oy.reshape(-1)), dim=-1)
    n = points.shape[0]
    key = torch.full((h * w,), torch.iinfo(torch.int64).max, dtype=torch.int64)
    for start in range(0, n, 256):
        chunk = points[start:start + 256]
        base = ((chunk - low) / res).floor().long()
        cells = (base.unsqueeze(1) + window).reshape(-1, 2)
        inside = (cells[:, 0] >= 0) & (cells[:, 0] < w) & (cells[:, 1] >= 0) & (cells[:, 1] < h)
        centre = low + (cells.double() + 0.5) * res
        owner = torch.arange(start, start + chunk.shape[0]).repeat_interleave(window.shape[0])
        dist = (centre - points[owner]).norm(dim=-1)
        packed = (dist * 1e5).round().long() * n + owner
        flat = cells[:, 1] * w + cells[:, 0]
        key.scatter_reduce_(0, flat[inside], packed[inside], reduce="amin")
    reached = key != torch.iinfo(torch.int64).max
    dist = torch.where(reached, (key // n).double() / 1e5, torch.full_like(key, 1e9, dtype=torch.float64))
    nearest = torch.where(reached, key % n, torch.full_like(key, -1))
    grid = GridMap.from_clearance((shape.half_width - dist).reshape(h, w), (float(low[0]), float(low[1])), res)
    tangent = torch.roll(points, -1, 0) - torch.roll(points, 1, 0)
    heading = torch.atan2(tangent[:, 1], tangent[:, 0])
    nearest_image = nearest.reshape(1, 1, h, w).float()
    return Track(name, grid, points.float(), heading.float(), spacing, shape.half_width, nearest_image)


# ----------------------------------------------------------------------------------- sensing, contact
def beam_angles(dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """The 60 kept beam angles relative to the heading: every 18th of 1080 evenly spread over 4.7 rad."""
    full = torch.linspace(-LIDAR_FOV / 2, LIDAR_FOV / 2, LIDAR_FULL_BEAMS, dtype=torch.float64)
    return full[::LIDAR_STRIDE].to(dtype)


def car_outline(resolution: float) -> torch.Tensor:
    """Points ``[P, 2]`` along the car's rectangle (car frame), no farther apart than ``resolution``."""
    hl, hw = CAR_LENGTH / 2, CAR_WIDTH / 2
    xs = torch.linspace(-hl, hl, int(math.ceil(CAR_LENGTH / resolution)) + 1)
    ys = torch.linspace(-hw, hw, int(math.ceil(CAR_WIDTH / resolution)) + 1)[1:-1]
    return torch.cat((
        torch.stack((xs, torch.full_like(xs, hw)), -1), torch.stack((xs, torch.full_like(xs, -hw)), -1),
        torch.stack((torch.full_like(ys, hl), ys), -1), torch.stack((torch.full_like(ys, -hl), ys), -1),
    ))


def scan(state: torch.Tensor, grid: GridMap) -> torch.Tensor:
    """The 60-beam LiDAR scan ``[..., 60]`` from the car's position along its heading."""
    angles = state[..., 4:5] + beam_angles(state.dtype).to(state.device)
    xy = state[..., None, 0:2].expand(*angles.shape, 2)
    return grid.cast(xy, angles)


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


# ------------------------------------------------------------------------------------------------ env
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
