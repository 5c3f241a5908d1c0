"""The headline: the main table of returns, and the per-task lines under it (verdicts, racing scores,
success at the last step, per-seed returns); shared by ``results/README.md`` and the project README."""
from __future__ import annotations

import math
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

from ccil_rl.methods import METHODS
from ccil_rl.report.load import load_reference
from ccil_rl.report.markdown import Column, render
from ccil_rl.report.names import NAMES, comparison_methods, data_label, pct, registered
from ccil_rl.report.published import PUBLISHED, PUBLISHED_SUCCESS
from ccil_rl.report.scores import expert_score, normalised_scores
from ccil_rl.schema import Comparison, MethodResult, Results

TABLE_LEGEND = (
    "Return: mean ± std over seeds of each seed's mean over its evaluation episodes, [95% bootstrap CI of the mean], "
    "success rate where the task has one (MetaWorld: its flag at any step; at the last step in the lines below). CCIL − X: mean per-seed difference (seeds where CCIL is higher, paired "
    "sign-flip permutation test over seeds, two-sided). Normalised: (score − random) / (expert − random), with the "
    "random policy measured on the same evaluation seeds (`python -m ccil_rl.references`)."
)
BASELINE = next(iter(METHODS))  # the verdicts weigh each method against the first registered one, plain BC


class _Row(NamedTuple):
    result: Results
    reference: dict[str, Any] | None  # the random policy's, for the normalised scores


def return_decimals(result: Results) -> int:
    """Decimals that give a row's returns three significant figures at its own scale (the largest mean return of
    its expert and methods): none from 100 up, so ``-0.856`` on a task whose returns are all near -1 is not "-1"."""
    means = [m["return_mean"] for m in result["methods"].values()] + [result["expert"]["return_mean"]]
    scale = max((abs(x) for x in means if x is not None), default=0.0)
    return 0 if scale >= 100 or scale == 0 else 2 - math.floor(math.log10(scale))


def _method_cell(method: str, row: _Row) -> str:
    m: MethodResult | None = row.result["methods"].get(method)
    if m is None:
        return "–"
    lo, hi = m["return_summary"]["ci95"]
    success = "" if m["success_rate"] is None else f", {pct(m['success_rate'])}"
    d = return_decimals(row.result)
    return f"{m['return_mean']:.{d}f} ± {m['return_std']:.{d}f} [{lo:.{d}f}, {hi:.{d}f}]{success}"


def _comparison_cell(key: str, row: _Row) -> str:
    c: Comparison | None = row.result["comparisons"].get(key)
    d = return_decimals(row.result)
    return "–" if c is None else f"{c['mean_difference']:+.{d}f} ({c['wins']}/{c['seeds']}, p = {c['p_value']:.2f})"


def _expert_cell(row: _Row) -> str:
    expert = row.result["expert"]
    if expert["return_mean"] is None:
        return "–"
    d = return_decimals(row.result)
    if expert.get("source") == "demonstrations":
        return f"{expert['return_mean']:.{d}f} (demonstrations)"
    return f"{expert['return_mean']:.{d}f}" + ("" if expert["success_rate"] is None else f", {pct(expert['success_rate'])}")


def _seeds_cell(row: _Row) -> str:
    methods = row.result["methods"]
    episodes = methods[next(iter(methods))]["per_seed"][0]["episodes"]
    return f"{len(row.result['seeds'])} × {episodes}"


def _budget_cell(row: _Row) -> str:
    """The budget, marked where a held-out run overrode its selection record or varied a field of it on purpose
    (``protocol.varied``, docs/protocol.md)."""
    mark = row.result.get("protocol") or {}
    notes = [f"{kind}: {', '.join(mark[kind])}" for kind in ("overridden", "varied") if mark.get(kind)]
    return row.result["budget"] + (f" ({'; '.join(notes)})" if notes else "")


def _normalised_cell(row: _Row) -> str:
    scores = list(normalised_scores(row.result, row.reference).values())
    cell = " / ".join("–" if s is None else f"{s:.2f}" for s in scores)
    if expert_score(row.result)[1] == "published D4RL expert" and any(s is not None for s in scores):
        cell += " (vs published expert)"
    return cell


def _published_cell(row: _Row) -> str:
    task = row.result["task"]
    if task in PUBLISHED:
        return " / ".join(f"{PUBLISHED[task][m][0]:.0f}" if m in PUBLISHED[task] else "–" for m in METHODS)
    if task in PUBLISHED_SUCCESS:
        return " / ".join(pct(PUBLISHED_SUCCESS[task].get(m)) for m in METHODS) + " success"
    return "–"


def _comparison_header(key: str) -> str:
    method, baseline = comparison_methods(key)
    return f"{NAMES[method]} − {NAMES[baseline]}"


def main_columns(results: dict[str, Results]) -> list[Column[_Row]]:
    """The main table's columns: one per registered method and one per comparison the results hold."""
    compared = dict.fromkeys(key for r in results.values() for key in r["comparisons"])
    displays = " / ".join(NAMES[m] for m in METHODS)
    return [
        Column("task", lambda row: row.result["task"]),
        Column("data", lambda row: data_label(row.result)),
        Column("budget", _budget_cell),
        Column("seeds × episodes", _seeds_cell),
        Column(NAMES["expert"], _expert_cell),
        *(Column(NAMES[m], partial(_method_cell, m)) for m in METHODS),
        *(Column(_comparison_header(key), partial(_comparison_cell, key)) for key in compared),
        Column(f"normalised {displays}", _normalised_cell),
        Column(f"paper {displays}", _published_cell),
    ]


def main_table(results: dict[str, Results], directory: Path) -> str:
    """One row per results file: returns with CIs, comparisons, normalised and published scores."""
    rows = [_Row(r, load_reference(directory, name)) for name, r in results.items()]
    return "\n".join(render(main_columns(results), rows))


def verdicts(results: dict[str, Results]) -> list[str]:
    """Per task, in words: each method's mean return against :data:`BASELINE`'s, and whether it is significant."""
    lines = []
    for r in results.values():
        for key, comp in r["comparisons"].items():
            method, baseline = comparison_methods(key)
            if baseline != BASELINE:
                continue
            verdict = "higher" if comp["mean_difference"] > 0 else "lower"
            significance = "significant at 5%" if comp["p_value"] < 0.05 else "not significant at 5%"
            lines.append(f"- {r['task']} ({data_label(r)}): {NAMES[method]}'s mean return is {verdict} than "
                         f"{NAMES[baseline]}'s by {abs(comp['mean_difference']):.{return_decimals(r)}f} "
                         f"({comp['wins']}/{comp['seeds']} seeds, "
                         f"p = {comp['p_value']:.3f}, {significance}).")
    return lines


def racing_lines(results: dict[str, Results]) -> list[str]:
    """The paper's two F1TENTH columns: success rate and score = return ÷ expert return."""
    lines = []
    for r in results.values():
        if r["task"] not in PUBLISHED_SUCCESS or r["expert"]["return_mean"] is None:
            continue
        expert, published = r["expert"]["return_mean"], PUBLISHED_SUCCESS[r["task"]]
        cells = ", ".join(f"{NAMES[m]} {pct(r['methods'][m]['success_rate'])} / {r['methods'][m]['return_mean'] / expert:.2f}"
                          for m in registered(r["methods"]))
        paper = ", ".join(f"{NAMES[m]} {pct(published[m])}" for m in registered(published))
        lines.append(f"- {r['task']}: success / score (return ÷ expert return {expert:.0f}): {cells}; paper success: {paper}.")
    return lines


def final_success_lines(results: dict[str, Results]) -> list[str]:
    """The stricter success rate (MetaWorld's flag at the episode's last step) where a task reports it."""
    lines = []
    for r in results.values():
        blocks = {NAMES["expert"]: r["expert"], **{NAMES[m]: r["methods"][m] for m in registered(r["methods"])}}
        if all("success_rate_at_end" in b for b in blocks.values()):
            cells = ", ".join(f"{name} {pct(b['success_rate_at_end'])}" for name, b in blocks.items())
            lines.append(f"- {r['task']}: success at the episode's last step (the table counts any step): {cells}.")
    return lines


def per_seed_lines(results: dict[str, Results]) -> list[str]:
    """Per task, each method's per-seed mean returns."""
    lines = []
    for r in results.values():
        lines.append(f"- **{r['task']}** ({data_label(r)}), seeds {r['seeds']}:")
        d = return_decimals(r)
        for method in registered(r["methods"]):
            values = ", ".join(f"{p['return_mean']:.{d}f}" for p in r["methods"][method]["per_seed"])
            lines.append(f"  - {NAMES[method]}: {values}")
    return lines


def summary_lines(results: dict[str, Results], directory: Path) -> list[str]:
    """The legend, the main table and the per-task lines under it, shared by the report and the README section."""
    return [TABLE_LEGEND, "", main_table(results, directory), "", *verdicts(results), *racing_lines(results),
            *final_success_lines(results), ""]
