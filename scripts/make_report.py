"""Tables and plots from the committed raw results: ``python scripts/make_report.py``.

Reads ``results/<task>.json`` (written by ``python -m ccil_rl``) and ``results/benchmarks/*.json`` (printed by
``benchmarks/*.py``), rewrites the README's results and performance sections between their markers and draws
``results/returns.png`` (per-seed returns per method and task).
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("bc", "noisebc", "ccil")
NAMES = {"bc": "BC", "noisebc": "NoiseBC", "ccil": "CCIL"}


def load_results(directory: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(directory.glob("*.json"))]  # results/<task>.json only


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.0f}%"


def results_markdown(results: list[dict]) -> str:
    lines = [
        "Return: mean ± std over seeds of each seed's mean over its evaluation episodes; success: share of episodes",
        "upright at the end. p: paired sign-flip permutation test over seeds (two-sided), CCIL vs BC.",
        "",
        "| task | budget | seeds × episodes | Expert | BC | NoiseBC | CCIL | CCIL − BC (wins, p) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        m = r["methods"]
        cells = []
        for method in METHODS:
            if method in m:
                cells.append(f"{m[method]['return_mean']:.0f} ± {m[method]['return_std']:.0f} ({_pct(m[method]['success_rate'])})")
            else:
                cells.append("–")
        comp = r["comparisons"].get("ccil_vs_bc")
        comp_cell = f"{comp['mean_difference']:+.0f} ({comp['wins']}/{comp['seeds']}, p = {comp['p_value']:.3f})" if comp else "–"
        episodes = m[next(iter(m))]["per_seed"][0]["episodes"]
        lines.append(
            f"| {r['task']} | {r['budget']} | {len(r['seeds'])} × {episodes} | "
            f"{r['expert']['return_mean']:.0f} ({_pct(r['expert']['success_rate'])}) | " + " | ".join(cells) + f" | {comp_cell} |"
        )
    lines += [""]
    for r in results:
        comp = r["comparisons"].get("ccil_vs_bc")
        if comp:
            verdict = "higher" if comp["mean_difference"] > 0 else "lower"
            significance = "significant at 5%" if comp["p_value"] < 0.05 else "not significant at 5%"
            lines.append(f"- {r['task']}: CCIL's mean return is {verdict} than BC's by {abs(comp['mean_difference']):.0f} "
                         f"({comp['wins']}/{comp['seeds']} seeds, p = {comp['p_value']:.3f}, {significance}).")
    lines += ["", "Per-seed mean returns (seed order as listed):", ""]
    for r in results:
        lines.append(f"- **{r['task']}**, seeds {r['seeds']}:")
        for method in METHODS:
            if method in r["methods"]:
                values = ", ".join(f"{p['return_mean']:.0f}" for p in r["methods"][method]["per_seed"])
                lines.append(f"  - {NAMES[method]}: {values}")
    lines += ["", "Labels and dynamics (means over seeds):", "",
              "| task | labels accepted / generated | mean distance to expert state | oracle label error (mean, p90) | model validation error ε | local ‖∂f̂/∂s‖ |",
              "|---|---|---|---|---|---|"]
    for r in results:
        lab = r["labels"]
        per = lab.get("per_seed", [])
        dist = sum(p["distance_mean"] or 0 for p in per) / max(1, len(per))
        p90 = [p["oracle_label_error_quantiles"]["p90"] for p in per if p.get("oracle_label_error_quantiles")]
        dyn = r.get("dynamics", [])
        eps = sum(d["validation_error_mean"] for d in dyn) / max(1, len(dyn)) if dyn else None
        loc = sum(d["local_lipschitz_mean"] for d in dyn) / max(1, len(dyn)) if dyn else None
        oracle = lab.get("oracle_label_error_mean")
        oracle_cell = f"{oracle:.2e}, {sum(p90) / len(p90):.2e}" if oracle is not None and p90 else "–"
        eps_cell = f"{eps:.2e}" if eps is not None else "–"
        loc_cell = f"{loc:.3f}" if loc is not None else "–"
        lines.append(f"| {r['task']} | {lab['accepted']} / {lab['generated']} | {dist:.2e} | {oracle_cell} | {eps_cell} | {loc_cell} |")
    diagnostics = sorted((ROOT / "results" / "diagnostics").glob("*.json"))
    if diagnostics:
        lines += ["", "Label coverage against BC's drift (`scripts/diagnose_labels.py`, development seed, `budget=default`; "
                  "distances in units of the expert data's per-dimension std; median / 90th percentile):", "",
                  "| task | demos | BC rollouts: distance to the nearest expert state | labels, task default | "
                  "DisturbedAction δ=0.1 | δ=1 | BackTrack (Newton) |", "|---|---|---|---|---|---|---|"]
        for path in diagnostics:
            d = json.loads(path.read_text())
            drift = d["bc_rollouts"]["drift_std_units"]
            def med(name: str) -> str:
                q = d["labels"].get(name, {}).get("distance_std_units")
                return f"{q['p50']:.1e} / {q['p90']:.1e}" if q else "–"

            lines.append(f"| {d['task']} | {d.get('demonstrations', '?')} | {drift['p50']:.1e} / {drift['p90']:.1e} | {med('task default')} | "
                         f"{med('disturbed_action δ=0.1')} | {med('disturbed_action δ=1')} | {med('backtrack newton')} |")
    env = results[0]["environment"] if results else {}
    lines += [
        "",
        f"Machine: {env.get('cpu', '?')}, torch {env.get('torch', '?')}, torchrl {env.get('torchrl', '?')}, "
        f"{env.get('threads', '?')} thread(s) per run. Generated by `python scripts/make_report.py` from `results/*.json`; "
        "the resolved config of each run is inside its file.",
        "",
        "![per-seed returns](results/returns.png)",
    ]
    return "\n".join(lines)


def plot_returns(results: list[dict], path: Path) -> None:
    fig, axes = plt.subplots(1, len(results), figsize=(4.5 * len(results), 3.6), squeeze=False)
    for ax, r in zip(axes[0], results):
        methods = [m for m in METHODS if m in r["methods"]]
        for i, method in enumerate(methods):
            values = [p["return_mean"] for p in r["methods"][method]["per_seed"]]
            ax.scatter([i] * len(values), values, alpha=0.6, s=18)
            ax.errorbar(i + 0.2, r["methods"][method]["return_mean"], yerr=r["methods"][method]["return_std"], fmt="o", color="k", capsize=3)
        ax.axhline(r["expert"]["return_mean"], color="gray", linestyle="--", label="expert")
        ax.set_xticks(range(len(methods)), [NAMES[m] for m in methods])
        ax.set_title(f"{r['task']} ({r['budget']}, {len(r['seeds'])} seeds)")
        ax.set_ylabel("return per episode")
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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


def update_readme(readme: Path, marker: str, section: str) -> None:
    text = readme.read_text()
    pattern = rf"(<!-- {marker}:begin -->\n).*?(\n<!-- {marker}:end -->)"
    new, count = re.subn(pattern, lambda m: m.group(1) + section + m.group(2), text, flags=re.S)
    if count != 1:
        sys.exit(f"README.md: {marker} markers not found")
    readme.write_text(new)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=ROOT / "results", help="folder of <task>.json files")
    parser.add_argument("--readme", type=Path, default=ROOT / "README.md", help="file with the results markers")
    args = parser.parse_args()
    results = load_results(args.results)
    if not results:
        sys.exit(f"no {args.results}/*.json to report")
    plot_returns(results, args.results / "returns.png")
    update_readme(args.readme, "results", results_markdown(results))
    performance = performance_markdown(args.results / "benchmarks")
    if performance is not None:
        update_readme(args.readme, "performance", performance)
    print(f"reported {len(results)} task(s)")


if __name__ == "__main__":
    main()
