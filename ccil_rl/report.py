"""Tables and plots from the committed raw results: ``python -m ccil_rl.report [results/]``.

Reads every ``results/<name>.json`` (written by ``python -m ccil_rl``), the random-policy references in
``results/references/`` and the benchmark outputs in ``results/benchmarks/``; writes ``results/README.md``
(the full report), ``results/returns.png`` (per-task means with 95% bootstrap CIs) and
``results/normalized.png`` (normalised scores across tasks), and refreshes the project README's results and
performance sections between their markers. The output depends on the JSON alone: running it twice changes
nothing.
"""
from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("bc", "noisebc", "ccil")
NAMES = {"expert": "Expert", "bc": "BC", "noisebc": "NoiseBC", "ccil": "CCIL"}
PNG_METADATA = {"Software": None}  # no version string: identical inputs give identical files

# The authors' published numbers (project page, 10 seeds; ``ccil-method`` §8): return mean, std across seeds.
# They used D4RL expert-v2 data with gym MuJoCo v3 and MetaWorld v2 envs.
PUBLISHED = {
    "hopper": {"expert": 3234.30, "bc": (1983.98, 672.66), "noisebc": (1563.56, 1012.02), "ccil": (2631.25, 303.86)},
    "walker2d": {"expert": 4592.30, "bc": (1922.55, 1410.09), "noisebc": (2893.21, 1076.89), "ccil": (3538.48, 573.23)},
    "ant": {"expert": 3879.70, "bc": (2965.20, 202.71), "noisebc": (3776.65, 442.13), "ccil": (3338.35, 474.17)},
    "halfcheetah": {"expert": 12135.00, "bc": (8309.31, 795.30), "noisebc": (8468.98, 738.83), "ccil": (8757.38, 379.12)},
    "metaworld_coffee_pull": {"expert": 4409.95, "bc": (3552.59, 233.41), "noisebc": (3072.86, 785.91), "ccil": (4168.46, 192.98)},
    "metaworld_button_press_topdown": {"expert": 3895.82, "bc": (3693.02, 104.99), "noisebc": (3663.44, 63.10), "ccil": (3775.22, 91.24)},
    "metaworld_coffee_push": {"expert": 4488.29, "bc": (1288.19, 746.37), "noisebc": (2551.11, 857.79), "ccil": (2484.19, 976.03)},
    "metaworld_drawer_close": {"expert": 4329.34, "bc": (3247.06, 468.73), "noisebc": (4226.71, 18.90), "ccil": (4145.45, 76.23)},
}
PUBLISHED_SUCCESS = {"f1tenth": {"expert": 1.0, "bc": 0.319, "noisebc": 0.393, "ccil": 0.564}}


def load_results(directory: Path) -> dict[str, dict]:
    """``{file stem: results}`` for the top-level ``*.json`` of ``directory``."""
    return {p.stem: json.loads(p.read_text()) for p in sorted(directory.glob("*.json"))}


def load_reference(directory: Path, name: str) -> dict | None:
    """The random-policy reference of ``name``; None when absent or still missing seeds (``--seeds`` runs)."""
    path = directory / "references" / f"{name}.json"
    reference = json.loads(path.read_text()) if path.exists() else None
    return None if reference is None or reference.get("seeds_missing") else reference


def expert_score(result: dict) -> tuple[float | None, str]:
    """The expert return used for normalisation and where it comes from."""
    if result["expert"]["return_mean"] is not None:
        return result["expert"]["return_mean"], "measured"
    published = PUBLISHED.get(result["task"], {}).get("expert")
    return (published, "published D4RL expert") if published is not None else (None, "none")


def normalised(value: float, random: float | None, expert: float | None) -> float | None:
    if random is None or expert is None or expert == random:
        return None
    return (value - random) / (expert - random)


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.0f}%"


def _source_label(source: str) -> str:
    """How the tables name a ``data.source``: whose demonstrations the policies learned from."""
    return {"expert": "our expert", "d4rl_paper": "paper's D4RL", "npz": "file"}.get(source, source)


def _data_label(result: dict) -> str:
    return _source_label(result["config"]["data"]["source"])


def _method_cell(m: dict) -> str:
    lo, hi = m["return_summary"]["ci95"]
    success = "" if m["success_rate"] is None else f", {_pct(m['success_rate'])}"
    return f"{m['return_mean']:.0f} ± {m['return_std']:.0f} [{lo:.0f}, {hi:.0f}]{success}"


def _comparison_cell(c: dict | None) -> str:
    return "–" if c is None else f"{c['mean_difference']:+.0f} ({c['wins']}/{c['seeds']}, p = {c['p_value']:.2f})"


def _published_cell(task: str) -> str:
    if task in PUBLISHED:
        p = PUBLISHED[task]
        return " / ".join(f"{p[m][0]:.0f}" for m in METHODS)
    if task in PUBLISHED_SUCCESS:
        return " / ".join(_pct(PUBLISHED_SUCCESS[task][m]) for m in METHODS) + " success"
    return "–"


def main_table(results: dict[str, dict], directory: Path) -> str:
    lines = [
        "| task | data | budget | seeds × episodes | Expert | BC | NoiseBC | CCIL | CCIL − BC | CCIL − NoiseBC "
        "| normalised BC / NoiseBC / CCIL | paper BC / NoiseBC / CCIL |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        m = r["methods"]
        episodes = m[next(iter(m))]["per_seed"][0]["episodes"]
        expert, source = expert_score(r)
        reference = load_reference(directory, name)
        random = reference["return_mean"] if reference else None
        expert_cell = "–" if r["expert"]["return_mean"] is None else (
            f"{r['expert']['return_mean']:.0f}" + ("" if r["expert"]["success_rate"] is None else f", {_pct(r['expert']['success_rate'])}"))
        scores = [normalised(m[k]["return_mean"], random, expert) if k in m else None for k in METHODS]
        score_cell = " / ".join("–" if s is None else f"{s:.2f}" for s in scores)
        if source == "published D4RL expert" and any(s is not None for s in scores):
            score_cell += " (vs published expert)"
        cells = [_method_cell(m[k]) if k in m else "–" for k in METHODS]
        lines.append(
            f"| {r['task']} | {_data_label(r)} | {r['budget']} | {len(r['seeds'])} × {episodes} | {expert_cell} | "
            + " | ".join(cells)
            + f" | {_comparison_cell(r['comparisons'].get('ccil_vs_bc'))} | {_comparison_cell(r['comparisons'].get('ccil_vs_noisebc'))}"
            + f" | {score_cell} | {_published_cell(r['task'])} |"
        )
    return "\n".join(lines)


TABLE_LEGEND = (
    "Return: mean ± std over seeds of each seed's mean over its evaluation episodes, [95% bootstrap CI of the mean], "
    "success rate where the task has one (MetaWorld: its flag at any step; at the last step in the lines below). CCIL − X: mean per-seed difference (seeds where CCIL is higher, paired "
    "sign-flip permutation test over seeds, two-sided). Normalised: (score − random) / (expert − random), with the "
    "random policy measured on the same evaluation seeds (`python -m ccil_rl.references`)."
)


def verdicts(results: dict[str, dict]) -> list[str]:
    lines = []
    for r in results.values():
        comp = r["comparisons"].get("ccil_vs_bc")
        if comp:
            verdict = "higher" if comp["mean_difference"] > 0 else "lower"
            significance = "significant at 5%" if comp["p_value"] < 0.05 else "not significant at 5%"
            lines.append(f"- {r['task']} ({_data_label(r)}): CCIL's mean return is {verdict} than BC's by "
                         f"{abs(comp['mean_difference']):.0f} ({comp['wins']}/{comp['seeds']} seeds, "
                         f"p = {comp['p_value']:.3f}, {significance}).")
    return lines


def racing_lines(results: dict[str, dict]) -> list[str]:
    """The paper's two F1TENTH columns: success rate and score = return ÷ expert return."""
    lines = []
    for r in results.values():
        if r["task"] not in PUBLISHED_SUCCESS or r["expert"]["return_mean"] is None:
            continue
        expert = r["expert"]["return_mean"]
        cells = ", ".join(f"{NAMES[m]} {_pct(r['methods'][m]['success_rate'])} / {r['methods'][m]['return_mean'] / expert:.2f}"
                          for m in METHODS if m in r["methods"])
        paper = ", ".join(f"{NAMES[m]} {_pct(PUBLISHED_SUCCESS[r['task']][m])}" for m in METHODS)
        lines.append(f"- {r['task']}: success / score (return ÷ expert return {expert:.0f}): {cells}; paper success: {paper}.")
    return lines


def final_success_lines(results: dict[str, dict]) -> list[str]:
    """The stricter success rate (MetaWorld's flag at the episode's last step) where a task reports it."""
    lines = []
    for r in results.values():
        blocks = {"Expert": r["expert"], **{NAMES[m]: r["methods"][m] for m in METHODS if m in r["methods"]}}
        if all("success_rate_at_end" in b for b in blocks.values()):
            cells = ", ".join(f"{name} {_pct(b['success_rate_at_end'])}" for name, b in blocks.items())
            lines.append(f"- {r['task']}: success at the episode's last step (the table counts any step): {cells}.")
    return lines


def per_seed_lines(results: dict[str, dict]) -> list[str]:
    lines = []
    for r in results.values():
        lines.append(f"- **{r['task']}** ({_data_label(r)}), seeds {r['seeds']}:")
        for method in METHODS:
            if method in r["methods"]:
                values = ", ".join(f"{p['return_mean']:.0f}" for p in r["methods"][method]["per_seed"])
                lines.append(f"  - {NAMES[method]}: {values}")
    return lines


def label_table(results: dict[str, dict]) -> list[str]:
    lines = ["| task | data | labels accepted / generated | mean distance to expert state | oracle label error (mean, p90) "
             "| model validation error ε | local ‖∂f̂/∂s‖ |", "|---|---|---|---|---|---|---|"]
    for r in results.values():
        lab = r["labels"]
        per = lab.get("per_seed", [])
        dist = sum(p["distance_mean"] or 0 for p in per) / max(1, len(per))
        p90 = [p["oracle_label_error_quantiles"]["p90"] for p in per if p.get("oracle_label_error_quantiles")]
        dyn = r.get("dynamics", [])
        eps = sum(d["validation_error_mean"] for d in dyn) / len(dyn) if dyn else None
        loc = sum(d["local_lipschitz_mean"] for d in dyn) / len(dyn) if dyn else None
        oracle = lab.get("oracle_label_error_mean")
        oracle_cell = f"{oracle:.2e}, {sum(p90) / len(p90):.2e}" if oracle is not None and p90 else "–"
        lines.append(f"| {r['task']} | {_data_label(r)} | {lab['accepted']} / {lab['generated']} | {dist:.2e} | {oracle_cell} | "
                     f"{'–' if eps is None else f'{eps:.2e}'} | {'–' if loc is None else f'{loc:.3f}'} |")
    return lines


KINDS = ("observation", "action", "kick")


def robustness_table(results: dict[str, dict]) -> list[str]:
    """Label-action error per method, returns at the largest perturbations, and the label certificates."""
    rows = {name: r for name, r in results.items() if r.get("robustness")}
    if not rows:
        return []
    lines = ["Label-action error: mean `‖π(s^G) − a^G‖` over accepted labels (appendix C.3; a label is one corrective "
             "action, not every one). Returns: mean over seeds under the largest observation perturbation, action "
             "perturbation and mid-episode velocity kick. Certificate: share of labels whose error under the true "
             "dynamics is within their Theorem 4.2/4.3 bound.", "",
             "| task | data | method | label-action error | return, observation σ | return, action σ | return, kick "
             "| labels within bound |", "|---|---|---|---|---|---|---|---|"]
    for r in rows.values():
        rob = r["robustness"]
        within = r["labels"].get("certificate_within_bound_fraction")
        for method in METHODS:
            if method not in rob["perturbation"]:
                continue
            err = (rob["label_action_error"] or {}).get(method)
            sweep = rob["perturbation"][method]
            cells = [f"{sweep[f'{kind}_return_mean'][-1]:.0f} ({sweep[f'{kind}_levels'][-1]:g})"
                     if f"{kind}_levels" in sweep else "–" for kind in KINDS]
            lines.append(f"| {r['task']} | {_data_label(r)} | {NAMES[method]} | {'–' if err is None else f'{err:.3g}'} | {' | '.join(cells)} | "
                         f"{_pct(within) if method == 'ccil' and within is not None else '–'} |")
    return lines


def certificate_table(results: dict[str, dict]) -> list[str]:
    """Per task, how the labels' errors under the truth compare with their Theorem 4.2/4.3 bounds: the share
    within, and both distributions (per-seed quantiles averaged over seeds), so a loose bound shows as loose."""
    rows = {name: [s["certificate"] for s in r["labels"].get("per_seed", []) if s.get("certificate", {}).get("labels")]
            for name, r in results.items()}
    rows = {name: certs for name, certs in rows.items() if certs}
    if not rows:
        return []
    lines = ["Label certificates: per seed, every accepted label's model error under the true dynamics against its "
             "theorem's bound (`ccil_rl.robustness.label_certificates`); quantiles are per seed, averaged over seeds. "
             "Undetermined: labels whose true next state the simulator cannot give (a velocity at the observation's clip).",
             "", "| task | data | theorem | labels checked | undetermined | within bound | error p50 / p90 | "
             "bound p50 / p90 | truth's local state Lipschitz figure (mean, source) |", "|---|---|---|---|---|---|---|---|---|"]
    for name, certs in rows.items():
        mean = lambda part, q: statistics.fmean(c[part][q] for c in certs)
        source = {c.get("true_lipschitz_from", "autograd") for c in certs}
        lines.append(f"| {results[name]['task']} | {_data_label(results[name])} | {certs[0]['theorem']} | {sum(c['labels'] for c in certs)} | "
                     f"{sum(c.get('undetermined', 0) for c in certs)} | "
                     f"{_pct(statistics.fmean(c['within_bound_fraction'] for c in certs))} | "
                     f"{mean('measured', 'p50'):.2g} / {mean('measured', 'p90'):.2g} | "
                     f"{mean('bound', 'p50'):.2g} / {mean('bound', 'p90'):.2g} | "
                     f"{statistics.fmean(c['true_state_lipschitz_mean'] for c in certs):.3g}, {', '.join(sorted(source))} |")
    return lines


SENSITIVITY_HEADER = ["| task | data | seeds | method | ‖∂π/∂s‖₂ | σ | ‖Δa‖ at each σ |", "|---|---|---|---|---|---|---|"]


def sensitivity_rows(record: dict) -> list[str]:
    """One row per method of a ``scripts/policy_sensitivity.py`` record: means over its seeds."""
    levels = record["observation_levels"]
    rows = []
    for method in METHODS:
        per = [seed[method] for seed in record["per_seed"].values() if method in seed]
        if not per:
            continue
        changes = " / ".join(f"{statistics.fmean(p[f'action_change_mean@{s:g}'] for p in per):.3g}" for s in levels)
        rows.append(f"| {record['task']} | {_source_label(record['data'])} | {len(per)} | {NAMES[method]} | "
                    f"{statistics.fmean(p['jacobian_norm_mean'] for p in per):.3g} | "
                    f"{' / '.join(f'{s:g}' for s in levels)} | {changes} |")
    return rows


LABEL_GEOMETRY_HEADER = ["| task | data | seeds | labels | nearest other expert state is s*_{t−1} "
                         "| distance p50 to source / to it | slope label–it p50 / p90 | slope consecutive expert pairs p50 / p90 |",
                         "|---|---|---|---|---|---|---|---|"]


def label_geometry_rows(record: dict) -> list[str]:
    """The row of a ``scripts/label_geometry.py`` record: means over its seeds."""
    per = list(record["per_seed"].values())

    def mean(key: str) -> str:
        return f"{statistics.fmean(p[key] for p in per):.3g}"

    return [f"| {record['task']} | {_source_label(record['data'])} | {len(per)} | {record['label_mode']}, {statistics.fmean(p['labels'] for p in per):.0f} per seed | "
            f"{100 * statistics.fmean(p['nearest_is_previous_fraction'] for p in per):.0f}% | "
            f"{mean('distance_to_source_p50')} / {mean('distance_to_nearest_other_p50')} | "
            f"{mean('label_slope_p50')} / {mean('label_slope_p90')} | "
            f"{mean('expert_slope_p50')} / {mean('expert_slope_p90')} |"]


LABEL_REACH_HEADER = ["| task | data | seeds | label reach p50 / p90 | method | drift p50 / p90 "
                      "| drift beyond the labels' p90 reach | nearer a label than any expert state |",
                      "|---|---|---|---|---|---|---|---|"]


def label_reach_rows(record: dict) -> list[str]:
    """One row per method of a ``scripts/label_reach.py`` record: means over its seeds."""
    per = list(record["per_seed"].values())
    head = (f"| {record['task']} | {_source_label(record['data'])} | {len(per)} | "
            f"{statistics.fmean(p['label_reach_p50'] for p in per):.3g} / "
            f"{statistics.fmean(p['label_reach_p90'] for p in per):.3g} | ")
    rows = []
    for method in METHODS:
        figures = [p["methods"][method] for p in per if method in p["methods"]]
        if not figures:
            continue

        def mean(key: str) -> float:
            return statistics.fmean(f[key] for f in figures)

        rows.append(f"{head}{NAMES[method]} | {mean('drift_p50'):.3g} / {mean('drift_p90'):.3g} | "
                    f"{100 * mean('beyond_reach_fraction'):.0f}% | {100 * mean('nearer_label_fraction'):.0f}% |")
    return rows


def records_table(directory: Path, intro: str, header: list[str], rows: Callable[[dict], list[str]]) -> list[str]:
    """``intro`` and a table of ``rows`` from every JSON record in ``directory`` ([] without any)."""
    files = sorted(directory.glob("*.json"))
    if not files:
        return []
    return [intro, "", *header, *(row for path in files for row in rows(json.loads(path.read_text())))]


def sensitivity_table(directory: Path) -> list[str]:
    """The policies' observation sensitivity on expert states, per task with a committed record."""
    return records_table(
        directory / "sensitivity",
        "Policy sensitivity on the expert's states (`scripts/policy_sensitivity.py` on a run's saved "
        "policies): the Jacobian's spectral norm `‖∂π/∂s‖₂` in raw observation units, and the executed "
        "action's change under the sweep's observation perturbation `(1 − σ)·s + σ·ξ`; means over seeds.",
        SENSITIVITY_HEADER, sensitivity_rows)


def label_geometry_table(directory: Path) -> list[str]:
    """Where the labels sit among the expert's states, per task with a committed record."""
    return records_table(
        directory / "label_geometry",
        "Label geometry (`scripts/label_geometry.py` on a run's saved dynamics models): for accepted labels, "
        "how often the nearest expert state other than the label's source is the previous state of its "
        "episode, the median distances (raw observation units), and the slope `‖Δa‖/‖Δs‖` a policy needs to "
        "fit a label and that neighbour, against the slope between consecutive expert pairs; means over seeds.",
        LABEL_GEOMETRY_HEADER, label_geometry_rows)


def label_reach_table(directory: Path) -> list[str]:
    """How far the labels reach against where the policies drift, per task with a committed record."""
    return records_table(
        directory / "label_reach",
        "Label reach (`scripts/label_reach.py` on a run's saved models and policies): the accepted labels' "
        "distance to their expert states, against each policy's drift, the distance of the states it visits on "
        "validation episodes (10 per seed by default; under the evaluation's perturbation) to the nearest expert state; in the "
        "policies' input units (the expert data's per-dimension std), means over seeds.",
        LABEL_REACH_HEADER, label_reach_rows)


def save_figure(fig: plt.Figure, path: Path) -> None:
    """Write ``fig`` as a PNG without a timestamp (reruns give identical files) and free it."""
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata=PNG_METADATA)
    plt.close(fig)


def plot_robustness(results: dict[str, dict], path: Path) -> bool:
    """Per task (one row each, so the figure stays readable as tasks are added): mean return against the size of
    each kind of perturbation (one column per kind)."""
    rows = [r for r in results.values() if r.get("robustness")]
    if not rows:
        return False
    fig, axes = plt.subplots(len(rows), len(KINDS), figsize=(3.8 * len(KINDS), 2.6 * len(rows)), squeeze=False)
    for row, r in enumerate(rows):
        pert = r["robustness"]["perturbation"]
        data = "" if r["config"]["data"]["source"] == "expert" else f" ({_data_label(r)})"
        for col, kind in enumerate(KINDS):
            ax = axes[row][col]
            for i, method in enumerate(m for m in METHODS if m in pert):
                if f"{kind}_levels" in pert[method]:
                    ax.plot(pert[method][f"{kind}_levels"], pert[method][f"{kind}_return_mean"], marker="o",
                            color=f"C{i}", label=NAMES[method])
            ax.set_title(f"{r['task']}{data}: {kind}", fontsize=9)
            ax.set_xlabel("velocity impulse" if kind == "kick" else "σ")
            ax.set_ylabel("return per episode")
        axes[row][0].legend(fontsize=8)
    save_figure(fig, path)
    return True


def _candidate_name(c: dict) -> str:
    if c["continuity"] == "none":
        return "unconstrained"
    return f"L̄={c['lipschitz']:g}, λ={c['penalty_weight']:g}, σ={c['sampling_sigma']:g}"


def selection_table(results: dict[str, dict]) -> list[str]:
    """Bound-based model selection (appendix D.3): which candidate each seed chose, and its bound."""
    rows = {name: r for name, r in results.items() if r.get("dynamics_selection")}
    if not rows:
        return []
    lines = ["Each seed trains every candidate on its training episodes and keeps the smallest label-error bound "
             "(`python -m ccil_rl dynamics=bound_selection`); ε is the validation error, L the largest measured local "
             "‖∂f̂/∂s‖. Distinct: candidates with different (ε, L), fewest and most over the seeds (a penalty that never "
             "binds trains the same model as its neighbours). Retrained: the chosen configuration was trained again with the "
             "budget's steps after a capped sweep.", "",
             "| task | candidates | distinct | criterion | chosen (seeds) | bound, chosen | bound, unconstrained | ε, L of chosen (in the sweep) | retrained |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows.values():
        records = r["dynamics_selection"]
        distinct = [len({(c["validation_error"], c["lipschitz_measured"]) for c in rec["candidates"]}) for rec in records]
        chosen = [rec["candidates"][rec["chosen"]] for rec in records]
        picks = "; ".join(f"{name} ({n})" for name, n in Counter(_candidate_name(c) for c in chosen).most_common())
        free = [c["bound"] for rec in records for c in rec["candidates"] if c["continuity"] == "none"]
        lines.append(
            f"| {r['task']} | {len(records[0]['candidates'])} × {len(records)} seeds | {min(distinct)}–{max(distinct)} | "
            f"`{records[0]['criterion']}` | {picks} | "
            f"{statistics.fmean(c['bound'] for c in chosen):.3g} | {'–' if not free else f'{statistics.fmean(free):.3g}'} | "
            f"{statistics.fmean(c['validation_error'] for c in chosen):.2e}, {statistics.fmean(c['lipschitz_measured'] for c in chosen):.3f} | "
            f"{'yes' if all(rec.get('retrained') for rec in records) else 'no'} |")
    return lines


def plot_selection(results: dict[str, dict], path: Path) -> bool:
    """Per task: every candidate's bound over the seeds (median, min-max), and how many seeds chose it."""
    rows = [r for r in results.values() if r.get("dynamics_selection")]
    if not rows:
        return False
    fig, axes = plt.subplots(len(rows), 1, figsize=(11, 3.6 * len(rows)), squeeze=False)
    for ax, r in zip(axes[:, 0], rows):
        records = r["dynamics_selection"]
        names = [_candidate_name(c) for c in records[0]["candidates"]]
        per_candidate = list(zip(*[[c["bound"] for c in rec["candidates"]] for rec in records]))
        median = [statistics.median(b) for b in per_candidate]
        low, high = [min(b) for b in per_candidate], [max(b) for b in per_candidate]
        picks = [sum(rec["chosen"] == i for rec in records) for i in range(len(names))]
        x = list(range(len(names)))
        ax.bar(x, median, color=["C1" if n else "C0" for n in picks])
        ax.errorbar(x, median, yerr=[[m - lo for m, lo in zip(median, low)], [hi - m for m, hi in zip(median, high)]],
                    fmt="none", ecolor="k", lw=0.8)
        for i, n in enumerate(picks):
            if n:
                ax.annotate(f"{n}×", (i, high[i]), ha="center", va="bottom", fontsize=8)
        ax.set_yscale("log")
        ax.set_xticks(x, names, rotation=75, fontsize=7)
        ax.set_ylabel("label-error bound")
        ax.set_title(f"{r['task']}: {records[0]['criterion']} (orange: chosen by some seed)", fontsize=9)
    save_figure(fig, path)
    return True


def diagnostics_table(directory: Path) -> list[str]:
    files = sorted((directory / "diagnostics").glob("*.json"))
    if not files:
        return []
    lines = ["Label coverage against BC's drift (`scripts/diagnose_labels.py`, development seed, `budget=default`; "
             "distances in units of the expert data's per-dimension std; median / 90th percentile):", "",
             "| task | demos | BC rollouts: distance to the nearest expert state | labels, task default | "
             "DisturbedAction δ=0.1 | δ=1 | BackTrack (Newton) |", "|---|---|---|---|---|---|---|"]
    for path in files:
        d = json.loads(path.read_text())
        drift = d["bc_rollouts"]["drift_std_units"]

        def quantiles(name: str) -> str:
            q = d["labels"].get(name, {}).get("distance_std_units")
            return f"{q['p50']:.1e} / {q['p90']:.1e}" if q else "–"

        lines.append(f"| {d['task']} | {d.get('demonstrations', '?')} | {drift['p50']:.1e} / {drift['p90']:.1e} | "
                     f"{quantiles('task default')} | {quantiles('disturbed_action δ=0.1')} | "
                     f"{quantiles('disturbed_action δ=1')} | {quantiles('backtrack newton')} |")
    return lines


def provenance(results: dict[str, dict]) -> list[str]:
    lines = ["| results file | machine | torch / torchrl | threads | evaluation seeds (env seed = offset + seed) |",
             "|---|---|---|---|---|"]
    for name, r in results.items():
        env = r["environment"]
        offset = r["config"]["eval"]["seed_offset"]
        lines.append(f"| `results/{name}.json` | {machines(r)} | {env.get('torch', '?')} / {env.get('torchrl', '?')} | "
                     f"{env.get('threads', '?')} | {r['seeds']} (offset {offset}) |")
    return lines


def machines(results: dict) -> str:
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


def plot_returns(results: dict[str, dict], path: Path) -> None:
    """Per task: each method's mean with its 95% bootstrap CI and the per-seed means, expert as a line."""
    fig, axes = plt.subplots(1, len(results), figsize=(3.8 * len(results), 3.4), squeeze=False)
    for ax, r in zip(axes[0], results.values()):
        methods = [m for m in METHODS if m in r["methods"]]
        for i, method in enumerate(methods):
            m = r["methods"][method]
            lo, hi = m["return_summary"]["ci95"]
            ax.bar(i, m["return_mean"], color=f"C{i}", alpha=0.7)
            ax.errorbar(i, m["return_mean"], yerr=[[m["return_mean"] - lo], [hi - m["return_mean"]]], color="k", capsize=4)
            values = [p["return_mean"] for p in m["per_seed"]]
            ax.scatter([i + 0.25] * len(values), values, color="k", s=8, alpha=0.5)
        if r["expert"]["return_mean"] is not None:
            ax.axhline(r["expert"]["return_mean"], color="gray", linestyle="--", label="expert")
            ax.legend(loc="best", fontsize=8)
        ax.set_xticks(range(len(methods)), [NAMES[m] for m in methods])
        ax.set_title(f"{r['task']} ({_data_label(r)})", fontsize=10)
        ax.set_ylabel("return per episode")
    save_figure(fig, path)


FLOOR = -1.0  # lowest normalised score the summary plot draws


def plot_normalised(results: dict[str, dict], directory: Path, path: Path) -> bool:
    """Normalised score of each method per task (only tasks with a random reference and an expert score)."""
    rows = []
    for name, r in results.items():
        reference = load_reference(directory, name)
        expert, _ = expert_score(r)
        if reference is None or expert is None:
            continue
        rows.append((f"{r['task']}\n({_data_label(r)})",
                     [normalised(r["methods"][m]["return_mean"], reference["return_mean"], expert) if m in r["methods"] else None
                      for m in METHODS]))
    if not rows:
        return False
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(rows) + 1.5), 3.4))
    width = 0.8 / len(METHODS)
    for j, method in enumerate(METHODS):
        xs = [i + (j - 1) * width for i, (_, scores) in enumerate(rows) if scores[j] is not None]
        ys = [scores[j] for _, scores in rows if scores[j] is not None]
        # scores far below the random policy (unbounded costs) are drawn at the floor with their value written
        ax.bar(xs, [max(y, FLOOR) for y in ys], width=width, label=NAMES[method], color=f"C{j}", alpha=0.8)
        for x, y in zip(xs, ys):
            if y < FLOOR:
                ax.text(x, FLOOR + 0.05, f"{y:.3g}", rotation=90, ha="center", va="bottom", fontsize=7)
    ax.set_ylim(FLOOR - 0.05, max(1.25, *(max(s for s in scores if s is not None) + 0.1 for _, scores in rows)))
    ax.axhline(1.0, color="gray", linestyle="--", linewidth=1)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set_xticks(range(len(rows)), [label for label, _ in rows], fontsize=8)
    ax.set_ylabel("(score − random) / (expert − random)")
    ax.legend(fontsize=8)
    save_figure(fig, path)
    return True


def performance_markdown(directory: Path) -> str | None:
    """A table of the committed benchmark outputs (``results/benchmarks/<name>.json``)."""
    files = sorted(directory.glob("*.json"))
    if not files:
        return None
    lines = ["| benchmark | case | ours | reference | ratio |", "|---|---|---|---|---|"]
    machines = set()
    for path in files:
        bench = json.loads(path.read_text())
        m = bench["machine"]
        machines.add(f"{m['cpu']}, {m['cores']} cores, {m['threads']} torch thread(s), torch {m['torch']}")
        for c in bench["cases"]:
            better = "higher is better" if c.get("higher_is_better") else "lower is better"
            lines.append(f"| {bench['benchmark']} | {c['name']} | {c['ours']:.4g} {c['unit']} | {c['reference']:.4g} {c['unit']} | "
                         f"{c['ratio']:.3g}× ({better}) |")
    lines += ["", "Machine: " + "; ".join(sorted(machines)) + ". Reproduce with `python benchmarks/<name>.py > results/benchmarks/<name>.json`."]
    return "\n".join(lines)


def summary_lines(results: dict[str, dict], directory: Path) -> list[str]:
    """The legend, the main table and the per-task lines under it, shared by the report and the README section."""
    return [TABLE_LEGEND, "", main_table(results, directory), "", *verdicts(results), *racing_lines(results),
            *final_success_lines(results), ""]


def full_report(results: dict[str, dict], directory: Path, has_normalised: bool) -> str:
    lines = ["# Results", "", "Generated by `python -m ccil_rl.report` from the JSON files in this folder; "
             "do not edit by hand.", "", *summary_lines(results, directory),
             "![per-task returns](returns.png)", ""]
    if has_normalised:
        lines += ["![normalised scores](normalized.png)", ""]
    lines += ["## Per-seed mean returns", "", *per_seed_lines(results), "",
              "## Labels and dynamics (means over seeds)", "", *label_table(results), ""]
    diagnostics = diagnostics_table(directory)
    if diagnostics:
        lines += ["## Label coverage", "", *diagnostics, ""]
    selection = selection_table(results)
    if selection:
        lines += ["## Dynamics-model selection", "", *selection, "", "![model selection](selection.png)", ""]
    robustness = robustness_table(results)
    if robustness:
        lines += ["## Robustness", "", *robustness, "", "![robustness](robustness.png)", ""]
    certificates = certificate_table(results)
    if certificates:
        lines += ["### Label certificates", "", *certificates, ""]
    sensitivity = sensitivity_table(directory)
    if sensitivity:
        lines += ["### Policy sensitivity", "", *sensitivity, ""]
    geometry = label_geometry_table(directory)
    if geometry:
        lines += ["### Label geometry", "", *geometry, ""]
    label_reach = label_reach_table(directory)
    if label_reach:
        lines += ["### Label reach", "", *label_reach, ""]
    lines += ["## Provenance", "", "Each results file holds its resolved config, budget, seeds, package versions "
              "and machine.", "", *provenance(results), ""]
    return "\n".join(lines)


def readme_section(results: dict[str, dict], directory: Path, has_normalised: bool) -> str:
    lines = [*summary_lines(results, directory),
             "Full report with per-seed values, label diagnostics and provenance: [results/README.md](results/README.md).",
             "", "![per-task returns](results/returns.png)"]
    if has_normalised:
        lines += ["", "![normalised scores](results/normalized.png)"]
    return "\n".join(lines)


def update_readme(readme: Path, marker: str, section: str) -> None:
    text = readme.read_text()
    pattern = rf"(<!-- {marker}:begin -->\n).*?(\n<!-- {marker}:end -->)"
    new, count = re.subn(pattern, lambda m: m.group(1) + section + m.group(2), text, flags=re.S)
    if count != 1:
        raise SystemExit(f"error: {readme}: the {marker} markers were not found")
    readme.write_text(new)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, nargs="?", default=ROOT / "results", help="folder of <name>.json files")
    parser.add_argument("--readme", type=Path, default=ROOT / "README.md",
                        help="file with the results/performance markers ('none' to skip)")
    args = parser.parse_args(argv)
    results = load_results(args.results)
    if not results:
        print(f"error: no results files in {args.results}", file=sys.stderr)
        return 2
    plot_returns(results, args.results / "returns.png")
    has_normalised = plot_normalised(results, args.results, args.results / "normalized.png")
    plot_robustness(results, args.results / "robustness.png")
    plot_selection(results, args.results / "selection.png")
    (args.results / "README.md").write_text(full_report(results, args.results, has_normalised))
    if str(args.readme) != "none":
        update_readme(args.readme, "results", readme_section(results, args.results, has_normalised))
        performance = performance_markdown(args.results / "benchmarks")
        if performance is not None:
            update_readme(args.readme, "performance", performance)
    print(f"reported {len(results)} results file(s) -> {args.results / 'README.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
