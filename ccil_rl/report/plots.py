"""The report's figures, written so that identical results give identical PNG files."""
from __future__ import annotations

import statistics
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ccil_rl.methods import METHODS  # noqa: E402
from ccil_rl.report.load import load_reference  # noqa: E402
from ccil_rl.report.names import KINDS, NAMES, candidate_name, data_label, registered  # noqa: E402
from ccil_rl.report.scores import expert_score, normalised_scores  # noqa: E402
from ccil_rl.schema import Results  # noqa: E402

PNG_METADATA = {"Software": None}  # no version string: identical inputs give identical files
FLOOR = -1.0  # lowest normalised score the summary plot draws


def save_figure(fig: plt.Figure, path: Path) -> None:
    """Write ``fig`` as a PNG without a timestamp (reruns give identical files) and free it."""
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata=PNG_METADATA)
    plt.close(fig)


def plot_returns(results: dict[str, Results], path: Path) -> None:
    """Per task: each method's mean with its 95% bootstrap CI and the per-seed means, expert as a line."""
    fig, axes = plt.subplots(1, len(results), figsize=(3.8 * len(results), 3.4), squeeze=False)
    for ax, r in zip(axes[0], results.values()):
        methods = registered(r["methods"])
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
        ax.set_title(f"{r['task']} ({data_label(r)})", fontsize=10)
        ax.set_ylabel("return per episode")
    save_figure(fig, path)


def plot_normalised(results: dict[str, Results], directory: Path, path: Path) -> bool:
    """Normalised score of each method per task (only tasks with a random reference and an expert score)."""
    rows = []
    for name, r in results.items():
        reference = load_reference(directory, name)
        if reference is None or expert_score(r)[0] is None:
            continue
        rows.append((f"{r['task']}\n({data_label(r)})", list(normalised_scores(r, reference).values())))
    if not rows:
        return False
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(rows) + 1.5), 3.4))
    width = 0.8 / len(METHODS)
    for j, method in enumerate(METHODS):
        offset = j - (len(METHODS) - 1) / 2  # bars side by side, centred on the task
        xs = [i + offset * width for i, (_, scores) in enumerate(rows) if scores[j] is not None]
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


def plot_robustness(results: dict[str, Results], path: Path) -> bool:
    """Per task (one row each, so the figure stays readable as tasks are added): mean return against the size of
    each kind of perturbation (one column per kind)."""
    rows = [r for r in results.values() if r.get("robustness")]
    if not rows:
        return False
    fig, axes = plt.subplots(len(rows), len(KINDS), figsize=(3.8 * len(KINDS), 2.6 * len(rows)), squeeze=False)
    for row, r in enumerate(rows):
        pert = r["robustness"]["perturbation"]
        data = "" if r["config"]["data"]["source"] == "expert" else f" ({data_label(r)})"
        for col, kind in enumerate(KINDS):
            ax = axes[row][col]
            for i, method in enumerate(registered(pert)):
                if f"{kind}_levels" in pert[method]:
                    ax.plot(pert[method][f"{kind}_levels"], pert[method][f"{kind}_return_mean"], marker="o",
                            color=f"C{i}", label=NAMES[method])
            ax.set_title(f"{r['task']}{data}: {kind}", fontsize=9)
            ax.set_xlabel("velocity impulse" if kind == "kick" else "σ")
            ax.set_ylabel("return per episode")
        axes[row][0].legend(fontsize=8)
    save_figure(fig, path)
    return True


def plot_selection(results: dict[str, Results], path: Path) -> bool:
    """Per task: every candidate's bound over the seeds (median, min-max), and how many seeds chose it."""
    rows = [r for r in results.values() if r.get("dynamics_selection")]
    if not rows:
        return False
    fig, axes = plt.subplots(len(rows), 1, figsize=(11, 3.6 * len(rows)), squeeze=False)
    for ax, r in zip(axes[:, 0], rows):
        records = r["dynamics_selection"]
        names = [candidate_name(c) for c in records[0]["candidates"]]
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
