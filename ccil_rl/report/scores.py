"""Normalised scores: a method's return between the random policy's (0) and the expert's (1)."""
from __future__ import annotations

from typing import Any

from ccil_rl.methods import METHODS
from ccil_rl.report.published import PUBLISHED
from ccil_rl.schema import Results


def expert_score(result: Results) -> tuple[float | None, str]:
    """The expert return used for normalisation and where it comes from: measured (or the demonstrations' own
    returns where the expert was not evaluated), else the paper's."""
    if result["expert"]["return_mean"] is not None:
        from_data = result["expert"].get("source") == "demonstrations"
        return result["expert"]["return_mean"], "demonstrations' returns" if from_data else "measured"
    published = PUBLISHED.get(result["task"], {}).get("expert")
    return (published, "published D4RL expert") if published is not None else (None, "none")


def normalised(value: float, random: float | None, expert: float | None) -> float | None:
    """``(value − random) / (expert − random)``; None without both anchors or when they coincide."""
    if random is None or expert is None or expert == random:
        return None
    return (value - random) / (expert - random)


def normalised_scores(result: Results, reference: dict[str, Any] | None) -> dict[str, float | None]:
    """Per registered method, its normalised mean return (None where it or an anchor is missing)."""
    expert, _ = expert_score(result)
    random = reference["return_mean"] if reference else None
    methods = result["methods"]
    return {m: normalised(methods[m]["return_mean"], random, expert) if m in methods else None for m in METHODS}
