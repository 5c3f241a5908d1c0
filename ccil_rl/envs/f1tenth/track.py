"""The F1TENTH tracks: closed-form centrelines, rasterised into the occupancy grid the LiDAR and collisions use.

**Track.** A closed loop defined in closed form (:data:`TRACK_SHAPES`), rasterised at 0.05 m per cell into
an occupancy grid (everything farther than the half width from the centreline is wall) with a distance field
for the LiDAR (:class:`~ccil_rl.envs.f1tenth.lidar.GridMap`). Each cell near the track also records its
nearest centreline point, which the pure-pursuit expert steers by.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import torch

from ccil_rl.envs.f1tenth.lidar import GridMap

RESOLUTION = 0.05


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
