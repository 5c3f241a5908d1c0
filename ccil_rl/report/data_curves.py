"""Data-efficiency curves in the report: ``results/curves/<task>.json`` (:mod:`ccil_rl.data_curves`) drawn as
``results/curves.png`` and read into words: from which demonstration count on a method with labels is
significantly better than one without, and from which count on the two no longer differ.

Not the learning curves of :mod:`ccil_rl.curves`. Scores are normalised, ``(score − random) / (expert −
random)``, by the curve's random policy and the expert's score at its largest count (the same at every count
where the expert is evaluated); without both anchors they stay returns. Differences are tested per count with
the paired sign-flip permutation test over seeds that ``results.json``'s comparisons use.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, NamedTuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ccil_rl.curve_schema import Curve, CurvePoint  # noqa: E402
from ccil_rl.methods import comparisons  # noqa: E402
from ccil_rl.report.load import load_records  # noqa: E402
from ccil_rl.report.markdown import Column, render  # noqa: E402
from ccil_rl.report.names import NAMES, data_label, registered  # noqa: E402
from ccil_rl.report.plots import FLOOR, save_figure  # noqa: E402
from ccil_rl.report.scores import expert_score, normalised  # noqa: E402
from ccil_rl.report.tables import error_share_cell  # noqa: E402
from ccil_rl.stats import paired_permutation_test, summarize  # noqa: E402

ALPHA = 0.05  # significance level of the per-count tests
INTRO = ("Data-efficiency curves (`python -m ccil_rl.data_curves`): each method's score against the number of "
         "demonstration episodes, every other setting the task's; normalised score (score − random) / (expert − "
         "random) where both are known, mean over seeds [95% bootstrap CI]. Significant: "
         f"p < {ALPHA:g} in the paired sign-flip permutation test over seeds, two-sided, at that count. The labels' "
         "oracle error ÷ distance is the labels table's, over the count's seeds (– in a curve written before its "
         "points kept their labels).")


class Scale(NamedTuple):
    """How a curve's returns are drawn: the map onto the plotted score, its name, and the references on it."""

    score: Callable[[float], float]
    label: str
    expert: float | None
    random: float | None


NORMALISED = "normalised score"  # the label of a curve drawn in normalised scores


class Difference(NamedTuple):
    """``method − baseline`` at one count: mean per-seed difference of scores, the test's p-value, the number of
    seeds on which the method is ahead and on which it is behind, and the seeds compared."""

    demos: int
    mean: float
    p_value: float
    ahead: int
    behind: int
    seeds: int


def load_curves(directory: Path) -> list[Curve]:
    """Every curve file of ``directory/curves/``, by file name ([] when there are none)."""
    return load_records(directory / "curves")


def scale(curve: Curve) -> Scale:
    """Normalised scores when the curve has a random reference and an expert score that differ, else returns."""
    expert, _ = expert_score({"task": curve["task"], "expert": curve["points"][-1]["expert"]})
    random = curve["random"]["return_mean"]
    if normalised(0.0, random, expert) is None:
        return Scale(lambda r: r, "return per episode", expert, random)
    return Scale(lambda r: normalised(r, random, expert), NORMALISED, 1.0, 0.0)


def methods(curve: Curve) -> list[str]:
    """The registered methods the curve measured, in the registry's order."""
    return registered(curve["points"][0]["methods"])


def seed_returns(point: CurvePoint, method: str) -> dict[int, float]:
    return {row["seed"]: row["return_mean"] for row in point["methods"][method]["per_seed"]}


def differences(curve: Curve, method: str, baseline: str) -> list[Difference]:
    """``method − baseline`` at every count, paired by seed."""
    score = scale(curve).score
    out = []
    for point in curve["points"]:
        a, b = seed_returns(point, method), seed_returns(point, baseline)
        seeds = sorted(a.keys() & b.keys())
        gaps = [score(a[s]) - score(b[s]) for s in seeds]
        out.append(Difference(point["demos"], sum(gaps) / len(seeds),
                              paired_permutation_test([a[s] for s in seeds], [b[s] for s in seeds]),
                              sum(g > 0 for g in gaps), sum(g < 0 for g in gaps), len(seeds)))
    return out


def smallest_p_value(seeds: int) -> float:
    """The smallest p-value the test can give with ``seeds`` paired seeds (every difference of one sign)."""
    return paired_permutation_test([1.0] * seeds, [0.0] * seeds)


def _counts(values: list[int]) -> str:
    return ", ".join(str(n) for n in values)


def unanimous(found: list[Difference], method: str) -> str:
    """Where the counts are not significant, the ones at which ``method`` is ahead (or behind) on every seed: the
    strongest result too few seeds can give ("" when there are none)."""
    quiet = [d for d in found if d.p_value >= ALPHA]
    ahead = [d.demos for d in quiet if d.ahead == d.seeds]
    behind = [d.demos for d in quiet if d.behind == d.seeds]
    parts = ([f"ahead on every seed at {_counts(ahead)}"] if ahead else []) + (
        [f"behind on every seed at {_counts(behind)}"] if behind else [])
    return f" ({NAMES[method]} is {' and '.join(parts)})" if parts else ""


def pair_finding(curve: Curve, method: str, baseline: str) -> str:
    """In words: where ``method`` is significantly better (and worse) than ``baseline``, where they meet, and where
    without significance it is ahead or behind on every seed."""
    found = differences(curve, method, baseline)
    better = [d.demos for d in found if d.p_value < ALPHA and d.mean > 0]
    worse = [d.demos for d in found if d.p_value < ALPHA and d.mean < 0]
    m, b = NAMES[method], NAMES[baseline]
    advantage = (f"{m}'s advantage over {b} is significant at demonstration counts {_counts(better)} (first at {better[0]})"
                 if better else f"{m}'s advantage over {b} is significant at no count")
    if worse:
        advantage += f", and {m} is significantly worse at {_counts(worse)}"
    differ = sorted(better + worse)
    if not differ:
        meeting = f"the two do not differ significantly at any count ({_counts(curve['demos'])})"
    elif differ[-1] == curve["demos"][-1]:
        meeting = f"they still differ at the largest count, {differ[-1]}"
    else:
        meet = next(n for n in curve["demos"] if n > differ[-1])
        meeting = f"they meet from {meet} demonstrations on (no significant difference at {meet} or more)"
    return f"- {curve['task']} ({data_label(curve)}): {advantage}; {meeting}{unanimous(found, method)}."


def findings(curve: Curve) -> list[str]:
    """Per task, one line per comparison, and one saying so where too few seeds ran for any to be significant."""
    lines = [pair_finding(curve, m, b) for m, b in comparisons(methods(curve))]
    seeds = len(curve["seeds"])
    floor = smallest_p_value(seeds)
    if floor >= ALPHA:
        lines.append(f"- {curve['task']} ({data_label(curve)}): with {seeds} seed(s) the test's smallest p-value is "
                     f"{floor:.3f}, so no difference can be significant at {ALPHA:.0%}.")
    return lines


def _score_cell(curve: Curve, method: str, point: CurvePoint) -> str:
    summary = summarize([scale(curve).score(r) for r in seed_returns(point, method).values()])
    lo, hi = summary["ci95"]
    return f"{summary['mean']:.2f} [{lo:.2f}, {hi:.2f}]"


def _difference_cell(curve: Curve, method: str, baseline: str, point: CurvePoint) -> str:
    d = next(d for d in differences(curve, method, baseline) if d.demos == point["demos"])
    return f"{d.mean:+.2f} (p = {d.p_value:.2f})"


def curve_table(curve: Curve) -> list[str]:
    """Per count: each method's score with its CI, each comparison, the labels' reach (their oracle error as a share
    of the distance they correct, "–" in curves written before points kept their labels), the demonstrations and
    the compute."""
    columns: list[Column[CurvePoint]] = [
        Column("demos", lambda p: str(p["demos"])),
        Column("transitions", lambda p: str(p["demonstrations"]["transitions"])),
        *(Column(NAMES[m], lambda p, m=m: _score_cell(curve, m, p)) for m in methods(curve)),
        *(Column(f"{NAMES[m]} − {NAMES[b]}", lambda p, m=m, b=b: _difference_cell(curve, m, b, p))
          for m, b in comparisons(methods(curve))),
        Column("labels' oracle error ÷ distance", lambda p: error_share_cell(p["labels"]) if "labels" in p else "–"),
        Column("compute (s, all seeds)", lambda p: f"{p['compute_s']['seeds_total']:.0f}"),
    ]
    return render(columns, curve["points"])


def _heading(curve: Curve) -> str:
    s = scale(curve)
    episodes = curve["points"][0]["methods"][methods(curve)[0]]["per_seed"][0]["episodes"]
    return (f"**{curve['task']}** ({data_label(curve)}), budget {curve['budget']}, seeds {curve['seeds']} × "
            f"{episodes} episodes, {s.label}:")


def section(directory: Path, image: str, *, tables: bool) -> list[str]:
    """The report's lines on the curves of ``directory`` ([] without any): the findings, with each task's table
    where ``tables``, and the figure at ``image``."""
    curves = load_curves(directory)
    if not curves:
        return []
    if tables:
        body = [line for c in curves for line in (_heading(c), "", *curve_table(c), "", *findings(c), "")]
    else:
        body = [*(line for c in curves for line in findings(c)), ""]
    return [INTRO, "", *body, f"![data-efficiency curves]({image})"]


def draw_curve(ax, curve: Curve) -> None:
    """One curve's panel: each method's mean score with its 95% bootstrap CI against the demonstration count (log
    axis), expert and random as horizontal lines. Normalised scores far below the random policy's (a count where
    every method fails) are drawn at the summary plot's floor with their value written, so that the counts where
    the methods differ stay readable."""
    s = scale(curve)
    floor = FLOOR if s.label == NORMALISED else -math.inf
    for i, method in enumerate(methods(curve)):
        summaries = [summarize([s.score(r) for r in seed_returns(p, method).values()]) for p in curve["points"]]
        means = [x["mean"] for x in summaries]
        ax.plot(curve["demos"], [max(m, floor) for m in means], marker="o", color=f"C{i}", label=NAMES[method])
        ax.fill_between(curve["demos"], [max(x["ci95"][0], floor) for x in summaries],
                        [max(x["ci95"][1], floor) for x in summaries], color=f"C{i}", alpha=0.2)
        for n, m in zip(curve["demos"], means):
            if m < floor:
                ax.annotate(f"{m:.3g}", (n, floor), textcoords="offset points", xytext=(4, 4 + 9 * i),
                            fontsize=7, color=f"C{i}")
    for value, name, style in ((s.expert, "expert", "--"), (s.random, "random", ":")):
        if value is not None:
            ax.axhline(value, color="gray", linestyle=style, linewidth=1, label=name)
    if floor > -math.inf and ax.get_ylim()[0] < floor:
        ax.set_ylim(bottom=floor - 0.05)
    ax.set_xscale("log")
    ax.set_xticks(curve["demos"], [str(n) for n in curve["demos"]])
    ax.minorticks_off()
    ax.set_xlabel("demonstration episodes")
    ax.set_ylabel(s.label)
    ax.set_title(f"{curve['task']} ({data_label(curve)})", fontsize=10)
    ax.legend(fontsize=7)


def plot_data_curves(directory: Path, path: Path) -> bool:
    """One panel per curve of ``directory`` (:func:`draw_curve`); False (nothing drawn) without curves."""
    curves = load_curves(directory)
    if not curves:
        return False
    cols = min(3, len(curves))
    rows = math.ceil(len(curves) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    for ax in axes.flat[len(curves):]:
        ax.set_visible(False)
    for ax, curve in zip(axes.flat, curves):
        draw_curve(ax, curve)
    save_figure(fig, path)
    return True
