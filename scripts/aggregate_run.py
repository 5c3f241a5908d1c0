"""Aggregate a run directory's per-seed results into ``results.json`` without training anything.

``python scripts/aggregate_run.py RUN_DIR [--out FILE] [--seeds 100 101 ...]``

Useful when the seeds of one configuration ran as separate jobs (several processes or machines writing
``RUN_DIR/seeds/seed<N>.json``): every seed file must carry the same config hash.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from omegaconf import OmegaConf

from ccil_rl.data.demos import load_demonstrations
from ccil_rl.artifacts import write_json
from ccil_rl.protocol import check_protocol
from ccil_rl.run.aggregate import aggregate, format_table, gathered_timings
from ccil_rl.run.task import make_task


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--out", type=Path, default=None, help="default: RUN_DIR/results.json")
    parser.add_argument("--seeds", type=int, nargs="*", default=None, help="default: the budget's seeds")
    parser.add_argument("--accept-hashes", nargs="*", default=(),
                        help="config hashes allowed besides the majority one (seeds run with configs known to be equivalent)")
    args = parser.parse_args()
    cfg = OmegaConf.load(args.run_dir / ".hydra" / "config.yaml")
    seeds = args.seeds if args.seeds else list(cfg.budget.seeds)
    cfg.seeds = None
    per_seed = []
    for seed in seeds:
        path = args.run_dir / "seeds" / f"seed{seed}.json"
        if not path.exists():
            sys.exit(f"error: {path} is missing: seed {seed} has not finished")
        per_seed.append(json.loads(path.read_text()))
    hashes = {r["config_hash"] for r in per_seed}
    if len(hashes - set(args.accept_hashes)) > 1:
        sys.exit(f"error: the seed files come from different configs ({sorted(hashes)}); see --accept-hashes")
    demos = load_demonstrations(args.run_dir / "demos.npz")
    timings = gathered_timings(per_seed)
    results = aggregate(cfg, make_task(cfg), seeds, per_seed, demos, timings)
    results["config_hashes"] = {r["seed"]: r["config_hash"] for r in per_seed}
    results["timings_note"] = "sum of the per-seed stage timings (seeds may have run in parallel jobs); demos not included"
    protocol = check_protocol(cfg)  # the held-out mark the run itself would have written
    if protocol is not None:
        results["protocol"] = protocol
    write_json(args.out or args.run_dir / "results.json", results)
    print(format_table(results))


if __name__ == "__main__":
    main()
