"""Aggregation over seeds: mean, std, IQM, bootstrap confidence interval, paired permutation test."""
from __future__ import annotations

import itertools
from typing import Sequence

import numpy as np


def iqm(values: Sequence[float]) -> float:
    """Interquartile mean: the mean of the middle 50% (inclusive of partial weights at the quartiles)."""
    x = np.sort(np.asarray(values, dtype=float))
    n = len(x)
    if n == 0:
        raise ValueError("iqm of an empty sequence")
    # weight each sorted sample by its overlap with [n/4, 3n/4]
    lo, hi = n / 4, 3 * n / 4
    edges = np.arange(n)
    weights = np.clip(np.minimum(edges + 1, hi) - np.maximum(edges, lo), 0, 1)
    return float((weights * x).sum() / weights.sum())


def bootstrap_ci(
    values: Sequence[float], *, confidence: float = 0.95, resamples: int = 10_000, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean."""
    x = np.asarray(values, dtype=float)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), size=(resamples, len(x)))].mean(1)
    alpha = (1 - confidence) / 2
    return float(np.quantile(means, alpha)), float(np.quantile(means, 1 - alpha))


def paired_permutation_test(
    a: Sequence[float], b: Sequence[float], *, resamples: int = 100_000, seed: int = 0
) -> float:
    """Two-sided p-value of ``mean(a − b) = 0`` by flipping the signs of per-seed differences.

    Exact (all 2^n sign patterns) for n ≤ 16 seeds, Monte Carlo otherwise.
    """
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if len(d) == 0:
        raise ValueError("permutation test needs at least one pair")
    observed = abs(d.mean())
    if len(d) <= 16:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=len(d))))
    else:
        signs = np.random.default_rng(seed).choice((1.0, -1.0), size=(resamples, len(d)))
    null = np.abs((signs * d).mean(1))
    return float((null >= observed - 1e-12).mean())


def summarize(values: Sequence[float]) -> dict:
    """Mean, std (ddof=1), IQM and 95% bootstrap CI of per-seed values."""
    x = np.asarray(values, dtype=float)
    lo, hi = bootstrap_ci(x) if len(x) > 1 else (float(x[0]), float(x[0]))
    return {
        "mean": float(x.mean()),
        "std": float(x.std(ddof=1)) if len(x) > 1 else 0.0,
        "iqm": iqm(x),
        "ci95": [lo, hi],
    }
