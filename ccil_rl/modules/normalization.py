"""Affine normalisation kept inside a module, so models take and return raw units."""
from __future__ import annotations

import torch
from torch import nn


MIN_SCALE = 1e-6  # a fitted standard deviation at or below it marks a constant dimension, which gets scale 1


class Normalizer(nn.Module):
    """``(x − loc) / scale`` with statistics stored as buffers (saved with the model's state dict).

    ``std_eps`` is added to every fitted standard deviation (d3rlpy's standard scaler adds 1e-3): it bounds how
    strongly a dimension the data hardly varies magnifies a small departure from it.
    """

    def __init__(self, dim: int, min_scale: float = MIN_SCALE, std_eps: float = 0.0) -> None:
        super().__init__()
        if std_eps < 0:
            raise ValueError(f"std_eps must be non-negative, got {std_eps}")
        self.min_scale = min_scale
        self.std_eps = std_eps
        self.register_buffer("loc", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))

    @torch.no_grad()
    def fit(self, data: torch.Tensor, weights: torch.Tensor | None = None) -> "Normalizer":
        """Mean and standard deviation (+ ``std_eps``) over the leading dimension; constant dimensions get scale 1.

        ``weights`` (one per row, any positive scale) fit the statistics of a weighted mixture, e.g. the
        distribution a mixed replay buffer samples from.
        """
        data = data.reshape(-1, data.shape[-1]).float()
        if weights is None:
            mean = data.mean(0)
            std = data.std(0) if data.shape[0] > 1 else torch.ones(data.shape[-1])
        else:
            w = (weights.reshape(-1, 1).float() / weights.sum())
            mean = (w * data).sum(0)
            std = (w * (data - mean).pow(2)).sum(0).sqrt() if data.shape[0] > 1 else torch.ones(data.shape[-1])
        self.loc.copy_(mean)
        self.scale.copy_(torch.where(std > self.min_scale, std + self.std_eps, torch.ones_like(std)))
        return self

    @torch.no_grad()
    def set_range(self, low: torch.Tensor, high: torch.Tensor) -> "Normalizer":
        """Min–max scaling of ``[low, high]`` onto ``[−1, 1]`` (a half-range below ``min_scale`` is floored there)."""
        low, high = torch.as_tensor(low, dtype=torch.float32), torch.as_tensor(high, dtype=torch.float32)
        self.loc.copy_((high + low) / 2)
        self.scale.copy_(((high - low) / 2).clamp_min(self.min_scale))
        return self

    @torch.no_grad()
    def fit_range(self, data: torch.Tensor) -> "Normalizer":
        """Min–max scaling of the data's per-dimension range onto ``[−1, 1]`` (d3rlpy's ``MinMaxActionScaler``)."""
        data = data.reshape(-1, data.shape[-1]).float()
        return self.set_range(data.min(0).values, data.max(0).values)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.loc) / self.scale

    def inverse(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.scale + self.loc
