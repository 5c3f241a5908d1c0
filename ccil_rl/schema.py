"""The ``results.json`` document, written down once: what a run's aggregate holds and the report reads.

:class:`Results` is the top level; the run's ``aggregate`` (``ccil_rl.run.aggregate``) writes it, a sweep's
aggregate has the same shape, and ``results/<name>.json`` are committed copies. Keys that some writer leaves
out, or that files written before they existed lack, sit in a ``total=False`` class: a reader must
``.get`` them. Lists of figures per level keep ``None`` where a level measured nothing (no success flag).
"""
from __future__ import annotations

from typing import Any, TypedDict


class ReturnSummary(TypedDict):
    """``ccil_rl.stats.summarize`` of the per-seed mean returns."""

    mean: float
    std: float
    iqm: float
    ci95: list[float]  # [low, high] of the 95% bootstrap interval of the mean


class _SeedScore(TypedDict):
    seed: int
    return_mean: float
    success_rate: float | None
    episodes: int
    optim_steps: int


class SeedScore(_SeedScore, total=False):
    """One seed's evaluation of one method."""

    success_rate_at_end: float  # tasks with a stricter final success (MetaWorld's flag at the last step)


class _MethodResult(TypedDict):
    return_mean: float
    return_std: float
    success_rate: float | None
    return_summary: ReturnSummary
    per_seed: list[SeedScore]


class MethodResult(_MethodResult, total=False):
    """One method over the seeds; ``Results.methods`` maps its registry name (``ccil_rl.methods``) to it."""

    success_rate_at_end: float
    return_median: float  # over every episode of every seed (ccil_rl.bounded_scores); older files lack it
    diverged_fraction: float | None  # share of those episodes that diverged; None: the task declares no divergence


class _ExpertResult(TypedDict):
    return_mean: float | None  # None: neither evaluated nor in the data (a file without rewards)
    success_rate: float | None


class ExpertResult(_ExpertResult, total=False):
    """The demonstrator's own score: over the seeds' evaluation episodes, or the demonstrations' own returns
    where the expert was not evaluated (``source``; files written before it existed lack it)."""

    success_rate_at_end: float
    source: str | None  # "evaluation", "demonstrations" (mean return of the demonstration episodes) or None
    episodes: int  # source "demonstrations": the demonstration episodes averaged


class Comparison(TypedDict):
    """A method against a baseline (``Results.comparisons["<method>_vs_<baseline>"]``), paired over seeds."""

    mean_difference: float
    wins: int
    seeds: int
    p_value: float
    test: str


class Quantiles(TypedDict):
    p50: float
    p90: float
    p99: float
    max: float


class Distribution(TypedDict):
    """Mean and quantiles of per-label figures (``ccil_rl.robustness``); None when there were no labels."""

    mean: float | None
    p50: float | None
    p90: float | None
    p99: float | None
    max: float | None


class _Certificate(TypedDict):
    labels: int
    within_bound_fraction: float | None
    measured: Distribution
    bound: Distribution


class Certificate(_Certificate, total=False):
    """A seed's Theorem 4.2/4.3 check of its labels (``robustness.label_certificates``)."""

    theorem: str  # "4.2" or "4.3"; absent, like the figures below, when no label was accepted
    undetermined: int  # absent in files written before it was counted
    accepted: int  # the accepted labels ``labels`` were drawn from (robustness.certificate_labels); absent before
    true_lipschitz_from: str
    distance_mean: float | None
    true_state_lipschitz_mean: float | None
    epsilon_mean: float | None  # BackTrack
    model_state_lipschitz_mean: float | None
    true_action_lipschitz_mean: float | None  # DisturbedAction
    delta_mean: float | None
    root_residual_mean: float | None


class _SeedLabels(TypedDict):
    generated: int
    converged: int
    accepted: int
    label_error_mean: float | None
    distance_mean: float | None
    oracle_label_error_mean: float | None
    oracle_label_error_quantiles: Quantiles | None


class SeedLabels(_SeedLabels, total=False):
    """One seed's corrective labels."""

    oracle_labels: int  # accepted labels the oracle could determine
    certificate: Certificate  # runs with robustness.enabled and a reachable truth


class _Labels(TypedDict):
    generated: int
    accepted: int
    label_error_mean: float | None
    oracle_label_error_mean: float | None


class Labels(_Labels, total=False):
    """The labels over the seeds."""

    per_seed: list[SeedLabels]  # absent when no method trained on labels
    certificate_within_bound_fraction: float
    certificates_checked_after_the_run: str  # a note: which script added the certificates later


class _DynamicsFigures(TypedDict):
    continuity: str
    optim_steps: int
    train_error_mean: float
    validation_error_mean: float
    validation_error_p95: float
    network_lipschitz_bound: float
    spectral_cap_bound: float | None
    local_lipschitz_mean: float
    local_lipschitz_max: float


class DynamicsFigures(_DynamicsFigures, total=False):
    """One trained dynamics model: its errors and Lipschitz figures."""

    slack_kept_fraction: float  # continuity=slack


class _Candidate(TypedDict):
    continuity: str
    validation_error: float
    lipschitz_measured: float
    lipschitz_target: float | None
    bound: float
    figures: DynamicsFigures
    chosen: bool


class Candidate(_Candidate, total=False):
    """One candidate of the bound-based model selection (``ccil_rl.selection``)."""

    lipschitz: float  # the sampling penalty's settings; absent for the unconstrained candidate
    penalty_weight: float
    sampling_sigma: float


class DynamicsSelection(TypedDict):
    """A seed's model selection (``dynamics=bound_selection``)."""

    seed: int
    criterion: str
    label_mode: str
    c_norm: float
    lipschitz: str
    chosen: int  # index into candidates
    candidates: list[Candidate]
    retrained: bool


class _Perturbation(TypedDict):
    observation_levels: list[float]
    observation_return_mean: list[float | None]
    observation_success_rate: list[float | None]
    action_levels: list[float]
    action_return_mean: list[float | None]
    action_success_rate: list[float | None]


class Perturbation(_Perturbation, total=False):
    """A method's returns against the size of each perturbation (``robustness.perturbation_sweep``)."""

    kick_levels: list[float]  # tasks with a velocity to kick
    kick_return_mean: list[float | None]
    kick_success_rate: list[float | None]


class LabelActionError(Distribution):
    labels: int


class _SeedRobustness(TypedDict):
    seed: int
    label_action_error: dict[str, LabelActionError] | None
    label_action_error_caveat: str
    perturbation: dict[str, Perturbation]


class SeedRobustness(_SeedRobustness, total=False):
    kicks_per_row: bool  # kicks counted each row's own steps; absent from records made before (docs/results.md)


class _Robustness(TypedDict):
    label_action_error: dict[str, float | None] | None  # per method: mean over seeds of the mean error
    label_action_error_caveat: str
    perturbation: dict[str, Perturbation]  # per method: means over seeds
    per_seed: list[SeedRobustness]


class Robustness(_Robustness, total=False):
    """The robustness figures over the seeds (``robustness.enabled=true``)."""

    measured_after_the_run: str  # a note: which script measured them on the saved policies
    kicks_per_row: bool  # every seed's kicks counted each row's own steps (absent: some seed's did not)


class _Environment(TypedDict):
    torch: str
    torchrl: str
    cpu: str
    threads: int


class Environment(_Environment, total=False):
    """The machine and versions behind a results file."""

    seed_cpus: dict[str, str]  # seed -> CPU, where seeds ran on several machines (newer files)


class Demonstrations(TypedDict):
    episodes: int
    transitions: int


class _Results(TypedDict):
    version: int
    task: str
    seeds: list[int]
    budget: str
    config: dict[str, Any]  # the resolved Hydra config (its schema is conf/)
    environment: Environment
    demonstrations: Demonstrations
    expert: ExpertResult
    methods: dict[str, MethodResult]
    comparisons: dict[str, Comparison]
    labels: Labels
    dynamics: list[DynamicsFigures]
    timings_s: dict[str, float]  # stage -> seconds; the stages vary with the run


class ProtocolMark(TypedDict):
    """What a held-out run's settings came from: its selection record, and the fields an allowed override changed."""

    record: str
    overridden: list[str] | None


class Results(_Results, total=False):
    """A ``results.json``: one task's configuration over its seeds."""

    dynamics_selection: list[DynamicsSelection]  # empty unless dynamics=bound_selection
    robustness: Robustness | None  # None when not measured; absent in older files
    timings_note: str  # a note on how timings_s was gathered, where it was merged by hand
    stage_parts_s: dict[str, dict[str, float]]  # stage -> part -> seconds summed over seeds (e.g. robustness)
    cpu_timings_s: dict[str, float]  # stage -> the process's CPU seconds summed over seeds, and seeds_total
    protocol: ProtocolMark  # held-out runs only (docs/protocol.md)
