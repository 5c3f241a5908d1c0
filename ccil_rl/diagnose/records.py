"""The diagnostics' record formats as tables: each :class:`RecordTable` is one kind's columns, shared by the kind
(which prints a record's table) and the report (which tabulates every committed record of that kind)."""
from __future__ import annotations

import statistics
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Callable, Generic, Iterable, NamedTuple

from ccil_rl.report.load import load_records
from ccil_rl.report.markdown import Column, Row, render
from ccil_rl.report.names import NAMES, registered, seed_span, source_label

Record = dict[str, Any]  # one kind's JSON record: ``task``, ``data`` and figures ``per_seed``


@dataclass(frozen=True)
class RecordTable(Generic[Row]):
    """A record format's table: ``rows_of(record)`` gives the rows ``columns`` render; ``folder`` under
    ``results/`` holds the committed records and ``intro`` says how they were measured."""

    folder: str
    intro: str
    columns: list[Column[Row]]
    rows_of: Callable[[Record], Iterable[Row]]

    def lines(self, record: Record) -> list[str]:
        """The table of one record: header, separator and its rows."""
        return render(self.columns, self.rows_of(record))

    def table(self, directory: Path) -> list[str]:
        """``intro`` and the table of every record in ``directory/folder`` ([] without any)."""
        records = load_records(directory / self.folder)
        if not records:
            return []
        return [self.intro, "", *render(self.columns, (row for record in records for row in self.rows_of(record)))]


class _Seeds(NamedTuple):
    """A record's figures over its seeds (of one method, where the record has several)."""

    record: Record
    per: list[dict[str, Any]]
    method: str = ""

    def mean(self, key: str) -> float:
        return statistics.fmean(p[key] for p in self.per)


_TASK = Column("task", lambda row: row.record["task"])
_DATA = Column("data", lambda row: source_label(row.record["data"]))
def _record_seeds(row: _Seeds) -> str:
    return seed_span([int(seed) for seed in row.record["per_seed"]])


_SEEDS = Column("seeds", _record_seeds)
_METHOD = Column("method", lambda row: NAMES[row.method])


def _per_method(record: Record, per_seed: Callable[[dict], dict]) -> list[_Seeds]:
    """One row per registered method measured on any seed; ``per_seed(seed)`` is that seed's methods."""
    seeds = list(record["per_seed"].values())
    methods = registered(m for seed in seeds for m in per_seed(seed))
    return [_Seeds(record, [per_seed(s)[m] for s in seeds if m in per_seed(s)], m) for m in methods]


def _means(spec: str, *keys: str) -> Callable[[_Seeds], str]:
    """A cell of the means over seeds of ``keys``, joined by " / "; "–" for a key some seed lacks (or has None:
    a record made before the figure, or a figure not measured)."""
    def cell(row: _Seeds) -> str:
        return " / ".join(format(row.mean(k), spec) if all(p.get(k) is not None for p in row.per) else "–"
                          for k in keys)
    return cell


# ------------------------------------------------------------------------------- policy_sensitivity
def _action_changes(row: _Seeds) -> str:
    return " / ".join(f"{row.mean(f'action_change_mean@{s:g}'):.3g}" for s in row.record["observation_levels"])


POLICY_SENSITIVITY = RecordTable(
    "sensitivity",
    "Policy sensitivity on the expert's states (`python -m ccil_rl.diagnose policy_sensitivity` on a run's "
    "saved policies): the Jacobian's spectral norm `‖∂π/∂s‖₂` in raw observation units, the executed action's "
    "distance from the expert's `‖π(s) − a*‖`, and its change under the sweep's observation perturbation "
    "`(1 − σ)·s + σ·ξ`; means over seeds.",
    [_TASK, _DATA, _SEEDS, _METHOD, Column("‖∂π/∂s‖₂", _means(".3g", "jacobian_norm_mean")),
     Column("‖π(s) − a*‖", _means(".3g", "expert_action_error_mean")),
     Column("σ", lambda row: " / ".join(f"{s:g}" for s in row.record["observation_levels"])),
     Column("‖Δa‖ at each σ", _action_changes)],
    lambda record: _per_method(record, lambda seed: seed))


# -------------------------------------------------------------------------------------- input_scales
def _noise_units(row: _Seeds) -> str:
    constant = _means(".3g", "constant_noise_units_p50", "constant_noise_units_max")(row)
    return f"{constant}; {_means('.3g', 'varying_noise_units_p50', 'varying_noise_units_max')(row)}"


INPUT_SCALES = RecordTable(
    "input_scales",
    "Input scales (`python -m ccil_rl.diagnose input_scales` on a run's saved policies): how many observation "
    "dimensions the demonstrations hold constant, each policy's median input scale on those and on the others, "
    "the evaluation's observation noise in the policy's input units (noise / scale, median / largest) on each, "
    "and, where measured, the mean return and success rate on validation episodes with the evaluation's "
    "perturbation and without it; means over seeds.",
    [_TASK, _DATA, _SEEDS, _METHOD,
     Column("constant dims", lambda row: f"{row.mean('constant_dimensions'):.0f} of {row.mean('dimensions'):.0f}"),
     Column("scale p50 constant / varying", _means(".2g", "constant_scale_p50", "varying_scale_p50")),
     Column("noise in input units p50 / max: constant dims; varying dims", _noise_units),
     Column("return perturbed / clean", _means(".4g", "return_perturbed", "return_clean")),
     Column("success perturbed / clean", _means(".2f", "success_perturbed", "success_clean"))],
    lambda record: _per_method(record, lambda seed: seed))


# ----------------------------------------------------------------------------------- label_geometry
LABEL_GEOMETRY = RecordTable(
    "label_geometry",
    "Label geometry (`python -m ccil_rl.diagnose label_geometry` on a run's saved dynamics models): for "
    "accepted labels, how often the nearest expert state other than the label's source is the previous state "
    "of its episode, the median distances (raw observation units), and the slope `‖Δa‖/‖Δs‖` a policy needs "
    "to fit a label and that neighbour, against the slope between consecutive expert pairs; means over seeds.",
    [_TASK, _DATA, _SEEDS,
     Column("labels", lambda row: f"{row.record['label_mode']}, {row.mean('labels'):.0f} per seed"),
     Column("nearest other expert state is s*_{t−1}", lambda row: f"{100 * row.mean('nearest_is_previous_fraction'):.0f}%"),
     Column("distance p50 to source / to it", _means(".3g", "distance_to_source_p50", "distance_to_nearest_other_p50")),
     Column("slope label–it p50 / p90", _means(".3g", "label_slope_p50", "label_slope_p90")),
     Column("slope consecutive expert pairs p50 / p90", _means(".3g", "expert_slope_p50", "expert_slope_p90"))],
    lambda record: [_Seeds(record, list(record["per_seed"].values()))])


# -------------------------------------------------------------------------------------- label_reach
def _reach(row: _Seeds) -> str:
    seeds = _Seeds(row.record, list(row.record["per_seed"].values()))
    return f"{seeds.mean('label_reach_p50'):.3g} / {seeds.mean('label_reach_p90'):.3g}"


LABEL_REACH = RecordTable(
    "label_reach",
    "Label reach (`python -m ccil_rl.diagnose label_reach` on a run's saved models and policies): the "
    "accepted labels' distance to their expert states, against each policy's drift, the distance of the "
    "states it visits on validation episodes (10 per seed by default; under the evaluation's perturbation) to "
    "the nearest expert state; in the policies' input units (the expert data's per-dimension std), means over "
    "seeds.",
    [_TASK, _DATA, _SEEDS,
     Column("label reach p50 / p90", _reach), _METHOD, Column("drift p50 / p90", _means(".3g", "drift_p50", "drift_p90")),
     Column("drift beyond the labels' p90 reach", lambda row: f"{100 * row.mean('beyond_reach_fraction'):.0f}%"),
     Column("nearer a label than any expert state", lambda row: f"{100 * row.mean('nearer_label_fraction'):.0f}%")],
    lambda record: _per_method(record, lambda seed: seed["methods"]))


# ----------------------------------------------------------------------------------- label_settings
def _coverage(labels: str, row: Record) -> str:
    q = row["labels"].get(labels, {}).get("distance_std_units")
    return f"{q['p50']:.1e} / {q['p90']:.1e}" if q else "–"


def _drift(row: Record) -> str:
    drift = row["bc_rollouts"]["drift_std_units"]
    return f"{drift['p50']:.1e} / {drift['p90']:.1e}"


LABEL_SETTINGS = RecordTable(
    "diagnostics",
    "Label coverage against BC's drift (`python -m ccil_rl.diagnose label_settings`, development seed, "
    "`budget=default`; distances in units of the expert data's per-dimension std; median / 90th percentile):",
    [Column("task", lambda row: row["task"]), Column("demos", lambda row: str(row.get("demonstrations", "?"))),
     Column("BC rollouts: distance to the nearest expert state", _drift),
     *(Column(header, partial(_coverage, labels)) for header, labels in (
         ("labels, task default", "task default"), ("DisturbedAction δ=0.1", "disturbed_action δ=0.1"),
         ("δ=1", "disturbed_action δ=1"), ("BackTrack (Newton)", "backtrack newton")))],
    lambda record: [record])
