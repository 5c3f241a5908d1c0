"""The report's tables below the headline: labels and dynamics, robustness, label certificates, model
selection and provenance, each read from the results files alone."""
from __future__ import annotations

import statistics
from collections import Counter, defaultdict
from functools import partial
from typing import NamedTuple

from ccil_rl.methods import METHODS
from ccil_rl.report.markdown import Column, render
from ccil_rl.report.names import KINDS, NAMES, candidate_name, data_label, pct, registered
from ccil_rl.schema import Certificate, Labels, Results


def _task(row: Results) -> str:
    return row["task"]


# ------------------------------------------------------------------------------------------ labels
def _mean_over(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def _oracle_cell(r: Results) -> str:
    per = r["labels"].get("per_seed", [])
    p90 = [p["oracle_label_error_quantiles"]["p90"] for p in per if p.get("oracle_label_error_quantiles")]
    oracle = r["labels"].get("oracle_label_error_mean")
    return f"{oracle:.2e}, {sum(p90) / len(p90):.2e}" if oracle is not None and p90 else "–"


def _mean_distance(labels: Labels) -> float:
    per = labels.get("per_seed", [])
    return sum(p["distance_mean"] or 0 for p in per) / max(1, len(per))


def _distance_cell(r: Results) -> str:
    return f"{_mean_distance(r['labels']):.2e}"


def error_share_cell(labels: Labels) -> str:
    """The oracle label error as a share of the label's distance: near 1 or above, a label misses its target by
    about as much as it moved from the expert's state (no net correction); well below 1, the labels correct."""
    oracle, distance = labels.get("oracle_label_error_mean"), _mean_distance(labels)
    return f"{oracle / distance:.2f}" if oracle is not None and distance > 0 else "–"


def _dynamics_cell(key: str, spec: str, r: Results) -> str:
    value = _mean_over([d[key] for d in r.get("dynamics", [])])
    return "–" if value is None else format(value, spec)


LABEL_COLUMNS: list[Column[Results]] = [
    Column("task", _task),
    Column("data", data_label),
    Column("labels accepted / generated", lambda r: f"{r['labels']['accepted']} / {r['labels']['generated']}"),
    Column("mean distance to expert state", _distance_cell),
    Column("oracle label error (mean, p90)", _oracle_cell),
    Column("oracle error ÷ distance", lambda r: error_share_cell(r["labels"])),
    Column("model validation error ε", partial(_dynamics_cell, "validation_error_mean", ".2e")),
    Column("local ‖∂f̂/∂s‖", partial(_dynamics_cell, "local_lipschitz_mean", ".3f")),
]


LABEL_INTRO = (
    "Oracle label error: how far a label's true next state (from the simulator) lands from its target. Divided by "
    "the label's distance to its expert state: near 1 or above, the label misses its target by about as much as it "
    "moved from the expert's state, so it brings no net correction; well below 1, it corrects.")


def label_table(results: dict[str, Results]) -> list[str]:
    """Per task: the labels accepted, how far and how wrong they are, and the dynamics model's figures."""
    return [LABEL_INTRO, "", *render(LABEL_COLUMNS, results.values())]


# -------------------------------------------------------------------------------------- robustness
class _MethodRow(NamedTuple):
    result: Results
    method: str


KICK_MARK = " †"
KICK_NOTE = (
    "† Kicked before each row counted its own steps: where an episode can end before the rollout's last step, "
    "the other rows' kicks came late, twice or not at all (docs/results.md, \"A defect in the committed kick "
    "figures\", lists the affected rows).")


def _kind_cell(kind: str, row: _MethodRow) -> str:
    sweep = row.result["robustness"]["perturbation"][row.method]
    if f"{kind}_levels" not in sweep:
        return "–"
    mark = KICK_MARK if kind == "kick" and _kicks_before_per_row(row.result) else ""
    return f"{sweep[f'{kind}_return_mean'][-1]:.0f} ({sweep[f'{kind}_levels'][-1]:g}){mark}"


def _kicks_before_per_row(result: Results) -> bool:
    """Whether ``result`` has kick figures measured before kicks were counted per row."""
    robustness = result["robustness"]
    return not robustness.get("kicks_per_row") and any("kick_levels" in s for s in robustness["perturbation"].values())


def _label_action_cell(row: _MethodRow) -> str:
    err = (row.result["robustness"]["label_action_error"] or {}).get(row.method)
    return "–" if err is None else f"{err:.3g}"


def _within_cell(row: _MethodRow) -> str:
    within = row.result["labels"].get("certificate_within_bound_fraction")
    return pct(within) if METHODS[row.method].needs_labels and within is not None else "–"


ROBUSTNESS_INTRO = (
    "Label-action error: mean `‖π(s^G) − a^G‖` over accepted labels (appendix C.3; a label is one corrective "
    "action, not every one). Returns: mean over seeds under the largest observation perturbation, action "
    "perturbation and mid-episode velocity kick. Certificate: share of labels whose error under the true "
    "dynamics is within their Theorem 4.2/4.3 bound.")
KIND_HEADERS = {"observation": "return, observation σ", "action": "return, action σ", "kick": "return, kick"}
ROBUSTNESS_COLUMNS: list[Column[_MethodRow]] = [
    Column("task", lambda row: row.result["task"]),
    Column("data", lambda row: data_label(row.result)),
    Column("method", lambda row: NAMES[row.method]),
    Column("label-action error", _label_action_cell),
    *(Column(KIND_HEADERS[kind], partial(_kind_cell, kind)) for kind in KINDS),
    Column("labels within bound", _within_cell),
]


def robustness_table(results: dict[str, Results]) -> list[str]:
    """Label-action error per method, returns at the largest perturbations, and the label certificates; a kick
    figure measured before kicks were counted per row is marked."""
    measured = [r for r in results.values() if r.get("robustness")]
    if not measured:
        return []
    rows = [_MethodRow(r, m) for r in measured for m in registered(r["robustness"]["perturbation"])]
    note = ["", KICK_NOTE] if any(_kicks_before_per_row(r) for r in measured) else []
    return [ROBUSTNESS_INTRO, "", *render(ROBUSTNESS_COLUMNS, rows), *note]


# ------------------------------------------------------------------------------------ certificates
class _Certificates(NamedTuple):
    result: Results
    certs: list[Certificate]  # one per seed that checked any label

    def mean(self, part: str, q: str) -> float:
        return statistics.fmean(c[part][q] for c in self.certs)


def _sources(row: _Certificates) -> str:
    return ", ".join(sorted({c.get("true_lipschitz_from", "autograd") for c in row.certs}))


CERTIFICATE_INTRO = (
    "Label certificates: per seed, every accepted label's model error under the true dynamics against its "
    "theorem's bound (`ccil_rl.robustness.label_certificates`); quantiles are per seed, averaged over seeds. "
    "Undetermined: labels whose true next state the simulator cannot give (a velocity at the observation's clip).")
CERTIFICATE_COLUMNS: list[Column[_Certificates]] = [
    Column("task", lambda row: row.result["task"]),
    Column("data", lambda row: data_label(row.result)),
    Column("theorem", lambda row: row.certs[0]["theorem"]),
    Column("labels checked", lambda row: str(sum(c["labels"] for c in row.certs))),
    Column("undetermined", lambda row: str(sum(c.get("undetermined", 0) for c in row.certs))),
    Column("within bound", lambda row: pct(statistics.fmean(c["within_bound_fraction"] for c in row.certs))),
    Column("error p50 / p90", lambda row: f"{row.mean('measured', 'p50'):.2g} / {row.mean('measured', 'p90'):.2g}"),
    Column("bound p50 / p90", lambda row: f"{row.mean('bound', 'p50'):.2g} / {row.mean('bound', 'p90'):.2g}"),
    Column("truth's local state Lipschitz figure (mean, source)",
           lambda row: f"{statistics.fmean(c['true_state_lipschitz_mean'] for c in row.certs):.3g}, {_sources(row)}"),
]


def certificate_table(results: dict[str, Results]) -> list[str]:
    """Per task, how the labels' errors under the truth compare with their Theorem 4.2/4.3 bounds: the share
    within, and both distributions (per-seed quantiles averaged over seeds), so a loose bound shows as loose."""
    rows = [_Certificates(r, [s["certificate"] for s in r["labels"].get("per_seed", [])
                              if s.get("certificate", {}).get("labels")]) for r in results.values()]
    rows = [row for row in rows if row.certs]
    return [CERTIFICATE_INTRO, "", *render(CERTIFICATE_COLUMNS, rows)] if rows else []


# --------------------------------------------------------------------------------------- selection
def _picks(r: Results) -> str:
    chosen = [rec["candidates"][rec["chosen"]] for rec in r["dynamics_selection"]]
    return "; ".join(f"{name} ({n})" for name, n in Counter(candidate_name(c) for c in chosen).most_common())


def _chosen_mean(key: str, r: Results) -> float:
    return statistics.fmean(rec["candidates"][rec["chosen"]][key] for rec in r["dynamics_selection"])


def _distinct(r: Results) -> str:
    counts = [len({(c["validation_error"], c["lipschitz_measured"]) for c in rec["candidates"]})
              for rec in r["dynamics_selection"]]
    return f"{min(counts)}–{max(counts)}"


def _unconstrained_bound(r: Results) -> str:
    free = [c["bound"] for rec in r["dynamics_selection"] for c in rec["candidates"] if c["continuity"] == "none"]
    return "–" if not free else f"{statistics.fmean(free):.3g}"


SELECTION_INTRO = (
    "Each seed trains every candidate on its training episodes and keeps the smallest label-error bound "
    "(`python -m ccil_rl dynamics=bound_selection`); ε is the validation error, L the largest measured local "
    "‖∂f̂/∂s‖. Distinct: candidates with different (ε, L), fewest and most over the seeds (a penalty that never "
    "binds trains the same model as its neighbours). Retrained: the chosen configuration was trained again with the "
    "budget's steps after a capped sweep.")
SELECTION_COLUMNS: list[Column[Results]] = [
    Column("task", _task),
    Column("candidates", lambda r: f"{len(r['dynamics_selection'][0]['candidates'])} × {len(r['dynamics_selection'])} seeds"),
    Column("distinct", _distinct),
    Column("criterion", lambda r: f"`{r['dynamics_selection'][0]['criterion']}`"),
    Column("chosen (seeds)", _picks),
    Column("bound, chosen", lambda r: f"{_chosen_mean('bound', r):.3g}"),
    Column("bound, unconstrained", _unconstrained_bound),
    Column("ε, L of chosen (in the sweep)",
           lambda r: f"{_chosen_mean('validation_error', r):.2e}, {_chosen_mean('lipschitz_measured', r):.3f}"),
    Column("retrained", lambda r: "yes" if all(rec.get("retrained") for rec in r["dynamics_selection"]) else "no"),
]


def selection_table(results: dict[str, Results]) -> list[str]:
    """Bound-based model selection (appendix D.3): which candidate each seed chose, and its bound."""
    rows = [r for r in results.values() if r.get("dynamics_selection")]
    return [SELECTION_INTRO, "", *render(SELECTION_COLUMNS, rows)] if rows else []


# -------------------------------------------------------------------------------------- provenance
def machines(results: Results) -> str:
    """The CPU the seeds ran on; several, each with its seeds, when they ran on different machines."""
    env = results["environment"]
    seed_cpus = env.get("seed_cpus")
    if not seed_cpus:
        return env.get("cpu", "?")
    by_cpu: dict[str, list[str]] = defaultdict(list)
    for seed in results["seeds"]:
        by_cpu[seed_cpus.get(str(seed), "unrecorded")].append(str(seed))
    if len(by_cpu) == 1:
        return next(iter(by_cpu))
    return "; ".join(f"{cpu} (seeds {', '.join(seeds)})" for cpu, seeds in by_cpu.items())


PROVENANCE_COLUMNS: list[Column[tuple[str, Results]]] = [
    Column("results file", lambda item: f"`results/{item[0]}.json`"),
    Column("machine", lambda item: machines(item[1])),
    Column("torch / torchrl", lambda item: f"{item[1]['environment'].get('torch', '?')} / {item[1]['environment'].get('torchrl', '?')}"),
    Column("threads", lambda item: str(item[1]["environment"].get("threads", "?"))),
    Column("evaluation seeds (env seed = offset + seed)",
           lambda item: f"{item[1]['seeds']} (offset {item[1]['config']['eval']['seed_offset']})"),
]


def provenance(results: dict[str, Results]) -> list[str]:
    """Per results file: the machine, versions, threads and evaluation seeds behind it."""
    return render(PROVENANCE_COLUMNS, results.items())
