"""Scores that one diverging episode cannot decide: the median episode return and the share of episodes that
diverge, beside the success rate.

A drone policy that drifts away returns −10⁶ to −10⁹ in a single episode (the reward is the negative squared
tracking error at every step), so the mean return of a hundred episodes says how far the worst one flew, not how
many flew. The median return and the diverged share count episodes instead. A task declares divergence as a mean
reward per step (``TaskSpec.divergence_reward``): an episode diverged when its return is below that reward times
the episode's steps.
"""
from __future__ import annotations

import statistics
from typing import Iterable, Mapping


def diverged(returns: Iterable[float], divergence_reward: float, steps: int) -> list[bool]:
    """Per episode: whether its return is below ``divergence_reward × steps`` (a non-finite return diverged)."""
    threshold = divergence_reward * steps
    return [not (r >= threshold) for r in returns]


def bounded_scores(evaluations: Iterable[Mapping], *, divergence_reward: float | None, steps: int) -> dict:
    """Pooled over the episodes of several evaluations (e.g. one per seed, each with ``returns`` and
    ``success``): ``return_median``, ``diverged_fraction`` (None where the task declares no divergence) and
    ``success_rate`` (None where the task has no success metric)."""
    evaluations = list(evaluations)
    returns = [float(r) for e in evaluations for r in e["returns"]]
    if not returns:
        raise ValueError("bounded_scores: no episodes")
    success = [s for e in evaluations for s in (e.get("success") or [])]
    share = None
    if divergence_reward is not None:
        flags = diverged(returns, divergence_reward, steps)
        share = sum(flags) / len(flags)
    return {
        "return_median": statistics.median(returns),
        "diverged_fraction": share,
        "success_rate": sum(success) / len(success) if success else None,
        "episodes": len(returns),
    }
