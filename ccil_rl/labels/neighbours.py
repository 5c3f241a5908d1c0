"""Exact nearest-neighbour search of labels (or visited states) among the expert's states."""
from __future__ import annotations

import torch


def nearest_rows(points: torch.Tensor, reference: torch.Tensor, exclude: torch.Tensor | None = None,
                 chunk: int = 1024) -> tuple[torch.Tensor, torch.Tensor]:
    """Distance to, and index of, each point's nearest ``reference`` row, skipping row ``exclude[i]`` for point
    ``i`` when given (e.g. a label's own source state).

    Distances are computed exactly, not by the matmul form, which cannot resolve the 1e-3 gaps between labels
    and expert states; ``chunk`` points at a time bound the memory to ``chunk × len(reference)`` floats.
    """
    if exclude is not None and exclude.shape[0] != points.shape[0]:
        raise ValueError(f"exclude has {exclude.shape[0]} rows for {points.shape[0]} points")
    distances, indices = [], []
    for i in range(0, points.shape[0], chunk):
        d = torch.cdist(points[i:i + chunk], reference, compute_mode="donot_use_mm_for_euclid_dist")
        if exclude is not None:
            d[torch.arange(d.shape[0]), exclude[i:i + chunk]] = float("inf")
        nearest = d.min(dim=1)
        distances.append(nearest.values)
        indices.append(nearest.indices)
    return torch.cat(distances), torch.cat(indices)
