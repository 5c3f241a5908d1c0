"""The paper against ours: per task the paper tabled, both sides' normalised scores and CCIL − BC.

Both sides are normalised with the random policy we measured on our evaluation seeds (``results/references/``);
the paper's scores with the paper's expert return, ours with our expert's (or, for ``data=d4rl_paper``, the
demonstrations' own). The paper ran gym MuJoCo v3 and MetaWorld v2 with D4RL expert-v2 data, we run v5 and v3, so
the anchors differ slightly between the sides; CCIL − BC is the difference of the normalised means, and only our
side has per-seed pairs for a p-value. F1TENTH's published figures are success rates.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

from ccil_rl.methods import METHODS
from ccil_rl.report.load import load_reference
from ccil_rl.report.markdown import Column, render
from ccil_rl.report.names import data_label, pct
from ccil_rl.report.published import PUBLISHED, PUBLISHED_SUCCESS
from ccil_rl.report.scores import normalised, normalised_scores
from ccil_rl.schema import Results

LEGEND = ("Normalised score (return − random) / (expert − random), BC / NoiseBC / CCIL; the random return is ours on "
          "both sides, the expert return each side's own. CCIL − BC: difference of the normalised means; ours with "
          "the seeds where CCIL is higher and the paired sign-flip p-value of the returns. F1TENTH: success rates. Our "
          "settings: the selection record a held-out row's settings came from (docs/protocol.md), or a row that "
          "predates the protocol.")


class _Row(NamedTuple):
    result: Results
    reference: dict[str, Any] | None


def _paper_scores(row: _Row) -> dict[str, float | None]:
    task, random = row.result["task"], row.reference["return_mean"] if row.reference else None
    published = PUBLISHED[task]
    return {m: normalised(published[m][0], random, published["expert"]) if m in published else None for m in METHODS}


def _scores_cell(scores: dict[str, float | None]) -> str:
    return " / ".join("–" if s is None else f"{s:.2f}" for s in scores.values())


def _difference(scores: dict[str, float | None]) -> float | None:
    return None if scores.get("ccil") is None or scores.get("bc") is None else scores["ccil"] - scores["bc"]


def _paper_cell(row: _Row) -> str:
    task = row.result["task"]
    if task in PUBLISHED_SUCCESS:
        return " / ".join(pct(PUBLISHED_SUCCESS[task].get(m)) for m in METHODS)
    return _scores_cell(_paper_scores(row))


def _ours_cell(row: _Row) -> str:
    if row.result["task"] in PUBLISHED_SUCCESS:
        return " / ".join(pct(row.result["methods"][m]["success_rate"]) if m in row.result["methods"] else "–"
                          for m in METHODS)
    return _scores_cell(normalised_scores(row.result, row.reference))


def _paper_difference_cell(row: _Row) -> str:
    task = row.result["task"]
    if task in PUBLISHED_SUCCESS:
        published = PUBLISHED_SUCCESS[task]
        return f"{100 * (published['ccil'] - published['bc']):+.0f} points"
    difference = _difference(_paper_scores(row))
    return "–" if difference is None else f"{difference:+.2f}"


def _ours_difference_cell(row: _Row) -> str:
    comparison = row.result["comparisons"].get("ccil_vs_bc")
    if comparison is None:
        return "–"
    methods = row.result["methods"]
    if row.result["task"] in PUBLISHED_SUCCESS:
        difference = f"{100 * (methods['ccil']['success_rate'] - methods['bc']['success_rate']):+.0f} points"
    else:
        value = _difference(normalised_scores(row.result, row.reference))
        difference = "–" if value is None else f"{value:+.2f}"
    return f"{difference} ({comparison['wins']}/{comparison['seeds']}, p = {comparison['p_value']:.2f})"


def _settings_cell(row: _Row) -> str:
    """Where the row's settings came from: its selection record (a held-out run of the protocol) or, for a row
    that predates the protocol, the release's settings and the defaults of its time."""
    mark = row.result.get("protocol")
    return f"`{mark['record']}`" if mark else "before the protocol"


COLUMNS: list[Column[_Row]] = [
    Column("task", lambda row: row.result["task"]),
    Column("our data", lambda row: data_label(row.result)),
    Column("paper", _paper_cell),
    Column("ours", _ours_cell),
    Column("paper CCIL − BC", _paper_difference_cell),
    Column("our CCIL − BC (wins, p)", _ours_difference_cell),
    Column("our settings", _settings_cell),
]


def paper_vs_ours_table(results: dict[str, Results], directory: Path) -> list[str]:
    """One row per results file of a task the paper tabled; [] when there is none."""
    rows = [_Row(r, load_reference(directory, name)) for name, r in results.items()
            if r["task"] in PUBLISHED or r["task"] in PUBLISHED_SUCCESS]
    return [LEGEND, "", *render(COLUMNS, rows)] if rows else []
