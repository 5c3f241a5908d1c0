"""How the report names things, the same in every table and figure: methods (from the registry), data
sources, perturbation kinds, dynamics-model candidates, and percentages."""
from __future__ import annotations

from typing import Iterable

from ccil_rl.methods import METHODS
from ccil_rl.schema import Candidate, Results

NAMES: dict[str, str] = {"expert": "Expert", **{m.name: m.display for m in METHODS.values()}}
KINDS = ("observation", "action", "kick")  # the robustness sweep's perturbations, in column order


def pct(x: float | None) -> str:
    """A share as a whole percentage; "–" when missing."""
    return "–" if x is None else f"{100 * x:.0f}%"


def registered(names: Iterable[str]) -> list[str]:
    """The registered methods among ``names`` (e.g. a result's ``methods`` keys), in the registry's order."""
    present = set(names)
    return [m for m in METHODS if m in present]


def comparison_methods(key: str) -> tuple[str, str]:
    """``(method, baseline)`` of a ``comparisons`` key such as ``ccil_vs_bc``."""
    method, baseline = key.split("_vs_")
    return method, baseline


def source_label(source: str) -> str:
    """How the tables name a ``data.source``: whose demonstrations the policies learned from."""
    return {"expert": "our expert", "d4rl_paper": "paper's D4RL", "npz": "file"}.get(source, source)


def data_label(result: Results) -> str:
    return source_label(result["config"]["data"]["source"])


def candidate_name(c: Candidate) -> str:
    """A model-selection candidate by its continuity settings."""
    if c["continuity"] == "none":
        return "unconstrained"
    return f"L̄={c['lipschitz']:g}, λ={c['penalty_weight']:g}, σ={c['sampling_sigma']:g}"


def seed_span(seeds: list[int]) -> str:
    """Which seeds a row measured, so development seeds (0–4) read apart from held-out ones (100–109): a run of
    three or more consecutive seeds as ``first–last``, others listed."""
    seeds = sorted(seeds)
    if len(seeds) >= 3 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))
