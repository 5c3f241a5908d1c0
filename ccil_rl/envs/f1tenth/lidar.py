"""The LiDAR: a grid map with a distance field, and the 60-beam scan sphere-traced on it.

:class:`GridMap` holds an occupancy grid as a distance field (clearance to the nearest wall, in cells), which
serves nearest-cell lookups (walls for collisions, the track's nearest centreline point) and ray casting.
The LiDAR sphere-traces each beam on it like f1tenth_gym's scan simulator (1080 beams over 4.7 rad, max
range 30 m, of which every 18th is kept: 60 beams; noise-free).
"""
from __future__ import annotations

import torch

# LiDAR: f1tenth_gym's 1080 beams over 4.7 rad, every 18th kept
LIDAR_FOV = 4.7
LIDAR_FULL_BEAMS = 1080
LIDAR_STRIDE = 18
NUM_BEAMS = LIDAR_FULL_BEAMS // LIDAR_STRIDE
MAX_RANGE = 30.0

_MAX_MARCH = 400  # sphere-tracing iterations; a beam advances at least one cell per iteration
_CHECK_EVERY = 4
_COMPACT_FROM = 2048  # beams; smaller batches are bound by per-call overhead, not by finished beams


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


def beam_angles(dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """The 60 kept beam angles relative to the heading: every 18th of 1080 evenly spread over 4.7 rad."""
    full = torch.linspace(-LIDAR_FOV / 2, LIDAR_FOV / 2, LIDAR_FULL_BEAMS, dtype=torch.float64)
    return full[::LIDAR_STRIDE].to(dtype)


def scan(state: torch.Tensor, grid: GridMap) -> torch.Tensor:
    """The 60-beam LiDAR scan ``[..., 60]`` from the car's position along its heading."""
    angles = state[..., 4:5] + beam_angles(state.dtype).to(state.device)
    xy = state[..., None, 0:2].expand(*angles.shape, 2)
    return grid.cast(xy, angles)
