"""Core-hours of the full published protocol (every row × 10 seeds), projected from side-by-side seeds.

The side-by-side benchmarks (``results/benchmarks/end_to_end_<row>.json``) give one seed's stage seconds at the
current code for one row of each domain. Another row of that domain is projected stage by stage as

    seconds(row, stage) = seconds(representative, stage) × old(row, stage) / old(representative, stage),

where ``old`` is the per-seed stage time both rows' committed results (``results/<row>.json``) recorded, from one
earlier code version: the change of code comes from the representative, the row's own size (episode length,
demonstrations, label count) from the committed rows. Where a row or stage has no committed figure, the ratio of
the two rows' committed totals stands in, and where the row has none at all, the representative's figures.
The ratios come from the rows as committed at ``--rows-at`` (default :data:`BEFORE_THE_RERUN`, the last revision
before a held-out row of the protocol replaced one), so the projection stays what it was as the rerun's rows land.
A row whose current results came from a held-out run of the protocol (a ``protocol`` mark naming its record)
shows its recorded seconds beside the projection: its CPU seconds where the run recorded them. A held-out row
whose domain has no side-by-side seed yet is listed with its recorded seconds alone, and counts in the recorded
total but not the projected one.

The rows still to run are then estimated from how the recorded rows came out: each representative's rows that
have both figures give a ratio recorded / projected (pooled over the rows, and its highest single-row value), and
a row still to run takes its projection times that ratio, or times 1 where its representative has no recorded row
yet. The estimate of the rows still to run is given at the pooled ratio and at the highest.

``python scripts/project_protocol_cost.py [--results results] [--rows-at REV] [--out results/cost/protocol_projection.json]``
"""
from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys
from pathlib import Path

STAGES = ("demos", "dynamics", "labels", "policies", "evaluation", "robustness")
SEEDS = 10

# the row whose side-by-side seed stands for each domain (f1tenth: the nearest measured, a torch simulator)
REPRESENTATIVES = {"pendulum": "pendulum_cont", "drone": "drone_flythrough", "mujoco": "hopper-d4rl_paper",
                   "metaworld": "metaworld_drawer_close", "f1tenth": "pendulum_cont"}
# the committed rows the ratios come from: the last revision before the rerun's first held-out row replaced one
BEFORE_THE_RERUN = "9ef79a7"
# the protocol's rows besides one per task: the paper's own demonstrations
DATA_ROWS = ("hopper-d4rl_paper", "walker2d-d4rl_paper")


def protocol_rows() -> dict[str, str]:
    """Every row of the published table and its domain."""
    rows = {}
    for domain in REPRESENTATIVES:
        for task in importlib.import_module(f"ccil_rl.domains.{domain}").TASKS:
            rows[task] = domain
    rows.update({row: "mujoco" for row in DATA_ROWS})
    return dict(sorted(rows.items()))


def per_seed_stages(results: dict) -> dict[str, float]:
    """A results file's stage seconds per seed."""
    seeds = len(results["seeds"])
    return {stage: results["timings_s"][stage] / seeds for stage in STAGES if stage in results["timings_s"]}


def side_by_side_seed(benchmark: dict) -> dict[str, float]:
    """The current code's stage seconds of an end-to-end benchmark's one seed."""
    task = benchmark["cases"][0]["name"].rsplit("_", 1)[0]
    return {case["name"][len(task) + 1:]: case["ours"] for case in benchmark["cases"]
            if case["name"][len(task) + 1:] in STAGES}


def project_row(measured: dict[str, float], old_row: dict[str, float] | None,
                old_rep: dict[str, float] | None) -> tuple[dict[str, float], str]:
    """One seed of a row projected from its representative's measured seed; how it was scaled."""
    if old_row is None or old_rep is None:
        return dict(measured), "the representative's seed (no committed figures to scale by)"
    total_ratio = sum(old_row.values()) / sum(old_rep.values())
    projected, by_total = {}, []
    for stage, seconds in measured.items():
        if old_row.get(stage) and old_rep.get(stage):
            projected[stage] = seconds * old_row[stage] / old_rep[stage]
        else:
            projected[stage] = seconds * total_ratio
            by_total.append(stage)
    how = "stage by stage" + (f" ({', '.join(by_total)} by the totals' ratio)" if by_total else "")
    return projected, how


def recorded_seconds(results: dict | None) -> float | None:
    """A held-out protocol row's recorded seconds over all its seeds (CPU seconds where recorded, which a paused
    or shared process does not inflate); None for any other file."""
    if not results or not (results.get("protocol") or {}).get("record"):
        return None
    if "cpu_timings_s" in results:
        return results["cpu_timings_s"]["seeds_total"]
    return sum(per_seed_stages(results).values()) * len(results["seeds"])


def committed_rows(results_dir: Path) -> dict[str, dict]:
    """The results files now in ``results_dir``, by row."""
    return {path.stem: json.loads(path.read_text()) for path in results_dir.glob("*.json")}


def committed_rows_at(revision: str, results_dir: Path) -> dict[str, dict]:
    """The results files of ``results_dir`` as committed at git ``revision``; one line when git cannot give them."""
    def git(*args: str) -> str:
        proc = subprocess.run(["git", *args], cwd=results_dir, capture_output=True, text=True)
        if proc.returncode != 0:
            reason = (proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
            sys.exit(f"error: --rows-at: git cannot read {revision!r} ({reason})")
        return proc.stdout
    prefix = git("rev-parse", "--show-prefix").strip()
    names = [n for n in git("ls-tree", "--full-tree", "--name-only", f"{revision}:{prefix}").split() if n.endswith(".json")]
    return {Path(n).stem: json.loads(git("show", f"{revision}:{prefix}{n}")) for n in names}


def projection(results_dir: Path, scaled_by: dict[str, dict] | None = None) -> dict:
    """The projection of every row; ``scaled_by``: the committed rows the ratios come from (default: those now in
    ``results_dir``)."""
    current = committed_rows(results_dir)
    committed = current if scaled_by is None else scaled_by
    benchmarks = results_dir / "benchmarks"
    rows, recorded_only, missing = [], [], []
    for row, domain in protocol_rows().items():
        representative = REPRESENTATIVES[domain]
        bench = benchmarks / f"end_to_end_{representative}.json"
        recorded = recorded_seconds(current.get(row))
        if not bench.exists():
            missing.append(row)
            if recorded is not None:
                recorded_only.append({"row": row, "recorded_core_h": recorded / 3600})
            continue
        old = {name: per_seed_stages(committed[name]) if name in committed else None for name in (row, representative)}
        seed, how = project_row(side_by_side_seed(json.loads(bench.read_text())), old[row], old[representative])
        rows.append({"row": row, "representative": representative, "scaled": how,
                     "projected_seed_s": seed, "projected_core_h": SEEDS * sum(seed.values()) / 3600,
                     "recorded_core_h": None if recorded is None else recorded / 3600})
    by_stage = {stage: SEEDS * sum(r["projected_seed_s"].get(stage, 0.0) for r in rows) / 3600 for stage in STAGES}
    ratios = calibration(rows)
    return {"seeds": SEEDS, "rows": rows, "projected_core_h": sum(r["projected_core_h"] for r in rows),
            "projected_core_h_by_stage": by_stage,
            "recorded_core_h": sum(r["recorded_core_h"] or 0.0 for r in [*rows, *recorded_only]),
            "rows_recorded": sum(r["recorded_core_h"] is not None for r in [*rows, *recorded_only]),
            "rows_recorded_not_projected": recorded_only,
            "rows_without_a_measured_representative": missing,
            "calibration": ratios, "still_to_run": still_to_run(rows, ratios)}


def calibration(rows: list[dict]) -> dict[str, dict]:
    """Per representative with recorded rows: recorded and projected core-hours of those rows, their pooled
    ratio and the highest single-row ratio."""
    groups: dict[str, list[dict]] = {}
    for r in rows:
        if r["recorded_core_h"] is not None and r["projected_core_h"] > 0:
            groups.setdefault(r["representative"], []).append(r)
    result = {}
    for representative, group in sorted(groups.items()):
        recorded = sum(r["recorded_core_h"] for r in group)
        projected = sum(r["projected_core_h"] for r in group)
        result[representative] = {"rows": [r["row"] for r in group], "recorded_core_h": recorded,
                                  "projected_core_h": projected, "ratio": recorded / projected,
                                  "highest_ratio": max(r["recorded_core_h"] / r["projected_core_h"] for r in group)}
    return result


def still_to_run(rows: list[dict], ratios: dict[str, dict]) -> dict:
    """The rows without a recorded figure, their projection, and the projection scaled by their representative's
    pooled and highest ratio (1 where the representative has no recorded row)."""
    pending = [r for r in rows if r["recorded_core_h"] is None]
    def scaled(key: str) -> float:
        return sum(r["projected_core_h"] * ratios.get(r["representative"], {}).get(key, 1.0) for r in pending)
    return {"rows": [r["row"] for r in pending], "projected_core_h": sum(r["projected_core_h"] for r in pending),
            "at_pooled_ratio_core_h": scaled("ratio"), "at_highest_ratio_core_h": scaled("highest_ratio"),
            "unscaled_rows": [r["row"] for r in pending if r["representative"] not in ratios]}


def table(result: dict) -> str:
    lines = ["| row | measured on | projected core-h (10 seeds) | recorded core-h |", "|---|---|---|---|"]
    for r in result["rows"]:
        recorded = f"{r['recorded_core_h']:.2f}" if r["recorded_core_h"] is not None else ""
        lines.append(f"| {r['row']} | {r['representative']} | {r['projected_core_h']:.2f} | {recorded} |")
    for r in result["rows_recorded_not_projected"]:
        lines.append(f"| {r['row']} | (not yet) | | {r['recorded_core_h']:.2f} |")
    lines.append(f"| **all {len(result['rows'])} projected rows** | | **{result['projected_core_h']:.1f}** | "
                 f"{result['recorded_core_h']:.1f} ({result['rows_recorded']} rows) |")
    lines.append("\nBy stage: " + ", ".join(f"{stage} {hours:.1f}" for stage, hours in
                                           sorted(result["projected_core_h_by_stage"].items(), key=lambda x: -x[1])))
    for representative, c in result["calibration"].items():
        lines.append(f"\nRecorded / projected on {representative}'s rows ({', '.join(c['rows'])}): "
                     f"{c['ratio']:.2f} pooled, {c['highest_ratio']:.2f} at most")
    pending = result["still_to_run"]
    if pending["rows"]:
        unscaled = f" ({', '.join(pending['unscaled_rows'])} unscaled)" if pending["unscaled_rows"] else ""
        lines.append(f"\nStill to run: {len(pending['rows'])} rows, {pending['projected_core_h']:.1f} core-h as "
                     f"projected, {pending['at_pooled_ratio_core_h']:.1f} at the pooled ratios and "
                     f"{pending['at_highest_ratio_core_h']:.1f} at the highest{unscaled}")
    if result["rows_without_a_measured_representative"]:
        lines.append(f"\nNot projected (no side-by-side seed of their domain yet): "
                     f"{', '.join(result['rows_without_a_measured_representative'])}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("results"))
    parser.add_argument("--rows-at", default=BEFORE_THE_RERUN,
                        help="git revision of the committed rows the ratios come from (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=None, help="where to write the projection as JSON")
    args = parser.parse_args(argv)
    if not (args.results / "benchmarks").is_dir():
        sys.exit(f"error: --results: {args.results} has no benchmarks/ folder")
    result = {"rows_at": args.rows_at, **projection(args.results, committed_rows_at(args.rows_at, args.results))}
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
