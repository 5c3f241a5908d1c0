"""A data-efficiency curve file, ``results/curves/<task>.json``, as TypedDicts: written by
:mod:`ccil_rl.data_curves`, read by :mod:`ccil_rl.report.data_curves` (the ``results.json`` parts it repeats are
:mod:`ccil_rl.schema`'s)."""
from __future__ import annotations

from typing import Any, TypedDict

from ccil_rl.schema import Demonstrations, Environment, ExpertResult, Labels, SeedScore


class MethodSeeds(TypedDict):
    per_seed: list[SeedScore]  # results.json's per-seed rows


class RandomSeed(TypedDict):
    seed: int
    return_mean: float
    success_rate: float | None


class RandomReference(TypedDict):
    """The uniform random policy on the curve's evaluation seeds (:func:`ccil_rl.references.reference_document`)."""

    task: str
    policy: str
    episodes_per_seed: int
    return_mean: float
    per_seed: list[RandomSeed]


class _CurvePoint(TypedDict):
    demos: int
    run_dir: str
    demonstrations: Demonstrations  # the episodes and transitions the methods learned from
    expert: ExpertResult
    methods: dict[str, MethodSeeds]
    compute_s: dict[str, float]  # the seeds' stage seconds and their sum seeds_total (reused seeds included)
    environment: Environment  # the machine and versions the seconds were measured on
    protocol: dict[str, Any] | None  # held-out seeds: the selection record the settings came from (run's mark)


class CurvePoint(_CurvePoint, total=False):
    """One demonstration count: the raw per-seed figures of its run and the compute behind them."""

    labels: Labels  # the run's labels (results.json's), per seed; absent from curves written before they were kept


class Curve(TypedDict):
    """``results/curves/<task>.json``: one task's points, in increasing demonstration count."""

    version: int
    task: str
    budget: str
    seeds: list[int]
    demos: list[int]
    overrides: list[str]  # the command's config overrides, the same at every count
    config: dict[str, Any]  # the resolved config shared by every point (task.demos: null)
    random: RandomReference
    points: list[CurvePoint]
