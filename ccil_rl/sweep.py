"""Aggregate a Hydra ``--multirun`` sweep: group finished jobs by configuration, list the failed ones.

``python -m ccil_rl.sweep SWEEP_DIR``

Every job directory holds its own per-seed files (``seeds/seed<N>.json``, each stamped with the hash of its
config and demonstrations). Jobs whose seed files share that hash are one configuration run over several
seeds (the usual ``seeds=[100],[101],...`` sweep), however many jobs and in whatever order they finished;
each configuration's ``results.json`` is written to ``SWEEP_DIR/aggregate/``. Jobs with ``failed.json``, or
with no results at all (killed), are reported and left out. Exit status 3 when any job failed.
"""
from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

from omegaconf import OmegaConf

from ccil_rl.data.demos import load_demonstrations
from ccil_rl.errors import ConfigError
from ccil_rl.artifacts import write_json
from ccil_rl.run.aggregate import aggregate, format_table, gathered_timings
from ccil_rl.run.task import make_task

FAILED_FILE = "failed.json"  # written by ``ccil_rl.__main__`` for a job that raised


def job_dirs(sweep_dir: Path) -> list[Path]:
    """The job directories of a sweep (those Hydra wrote a ``.hydra/config.yaml`` into), in job order."""
    def job_number(job: Path) -> tuple[int, str]:
        prefix = job.name.split("_", 1)[0]
        return (int(prefix) if prefix.isdigit() else -1, job.name)

    return sorted((p.parent.parent for p in sweep_dir.glob("*/.hydra/config.yaml")), key=job_number)


def aggregate_sweep(sweep_dir: str | Path) -> dict:
    """Aggregate every configuration of the sweep; write ``aggregate/*.json`` and ``sweep_summary.json``."""
    sweep_dir = Path(sweep_dir)
    jobs = job_dirs(sweep_dir)
    if not jobs:
        raise ConfigError(f"sweep: no Hydra job directories under '{sweep_dir}'")
    groups: dict[str, dict] = defaultdict(lambda: {"jobs": [], "seeds": {}})
    failed = []
    for job in jobs:
        if (job / FAILED_FILE).exists():
            info = json.loads((job / FAILED_FILE).read_text())
            failed.append({"job": job.name, "error": info["error"]})
            continue
        if not (job / "results.json").exists():
            failed.append({"job": job.name, "error": "no results.json (the job did not finish)"})
            continue
        for seed_file in sorted((job / "seeds").glob("seed*.json")):
            record = json.loads(seed_file.read_text())
            group = groups[record["config_hash"]]
            group["jobs"].append(job)
            group["seeds"].setdefault(record["seed"], record)
    summary = {"sweep": str(sweep_dir), "jobs": len(jobs), "failed": failed, "configurations": []}
    for digest, group in groups.items():
        first = group["jobs"][0]
        cfg = OmegaConf.load(first / ".hydra" / "config.yaml")
        seeds = sorted(group["seeds"])
        cfg.seeds = seeds
        per_seed = [group["seeds"][s] for s in seeds]
        timings = gathered_timings(per_seed)
        results = aggregate(cfg, make_task(cfg), seeds, per_seed,
                            load_demonstrations(first / "demos.npz"), timings)
        results["jobs"] = sorted({j.name for j in group["jobs"]})
        out = sweep_dir / "aggregate" / f"{cfg.task.name}-{digest[:12]}.json"
        write_json(out, results)
        summary["configurations"].append({"task": cfg.task.name, "config_hash": digest, "seeds": seeds,
                                          "jobs": results["jobs"], "results": str(out.relative_to(sweep_dir))})
    write_json(sweep_dir / "sweep_summary.json", summary)
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=Path)
    args = parser.parse_args(argv)
    try:
        summary = aggregate_sweep(args.sweep_dir)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for conf in summary["configurations"]:
        print(format_table(json.loads((args.sweep_dir / conf["results"]).read_text())))
        numbers = ", ".join(job.split("_", 1)[0] for job in conf["jobs"])
        print(f"  from job(s) {numbers} -> {conf['results']}\n")
    for fail in summary["failed"]:
        print(f"failed: {fail['job']}: {fail['error']}", file=sys.stderr)
    print(f"{len(summary['configurations'])} configuration(s) from {summary['jobs'] - len(summary['failed'])} "
          f"finished job(s); {len(summary['failed'])} failed")
    return 3 if summary["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
