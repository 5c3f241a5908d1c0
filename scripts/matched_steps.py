"""Does BC catch up with CCIL when it trains for as many optimiser steps?

Every method passes ``policy.epochs`` times over its own training set (the release's rule), so CCIL, whose training
set is the demonstrations plus their labels, takes more optimiser steps than BC: twice as many with one BackTrack
label a transition, 21 times with 20 DisturbedAction draws. This script runs, on the task's development seeds and
episodes, with every setting its selection record chose, at each demonstration count: BC and CCIL as configured,
then BC with ``policy.epochs`` multiplied by CCIL's steps over BC's (rounded to a whole factor), and writes one
JSON record of their per-seed returns and steps.

    PYTHONPATH=. python scripts/matched_steps.py pendulum_cont --demos 5 50 --runs RUNS \
        --out results/diagnostics/matched_steps/pendulum_cont.json

A run folder that already holds a variant's seeds is reused (the run's own resume).
"""
from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from ccil_rl.artifacts import read_json, write_json
from ccil_rl.config import compose_config
from ccil_rl.protocol.select import development_overrides
from ccil_rl.run import run


def selection_overrides(task: str, records: Path) -> list[str]:
    """The selection's own overrides (without its progress switch) and its chosen settings."""
    record = read_json(records / f"{task}.json")["protocol"]
    return [o for o in record["overrides"] if not o.startswith("progress")] + record["chosen_overrides"]


def run_variant(base: list[str], runs: Path, demos: int, method: str, epochs: float | None) -> dict:
    """One method at one demonstration count on the development seeds; ``epochs`` None keeps the task's."""
    overrides = [*base, f"task.demos={demos}"]
    epochs = float(compose_config(overrides).policy.epochs) if epochs is None else epochs
    overrides.append(f"policy.epochs={epochs:g}")
    dev = development_overrides(compose_config(overrides), runs / f"shared-d{demos}")
    cfg = compose_config([*overrides, *dev, f"methods=[{method}]"])
    run_dir = runs / f"{method}-d{demos}-e{epochs:g}"
    results = run(cfg, run_dir)
    scores = results["methods"][method]
    per_seed = scores["per_seed"]
    return {
        "method": method, "demos": demos, "epochs": epochs,
        "seeds": [m["seed"] for m in per_seed],
        "returns": [m["return_mean"] for m in per_seed],
        "return_mean": scores["return_mean"],
        "success_rate": [m.get("success_rate") for m in per_seed],
        "optim_steps": [m["optim_steps"] for m in per_seed],
        "environment": results["environment"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("task")
    parser.add_argument("--demos", type=int, nargs="+", required=True, help="demonstration counts")
    parser.add_argument("--runs", type=Path, required=True, help="folder for the runs (reused when present)")
    parser.add_argument("--records", type=Path, default=Path("results/selection"), help="selection records")
    parser.add_argument("--out", type=Path, required=True, help="the JSON record to write")
    parser.add_argument("--extra", nargs="*", default=[], help="overrides after the record's (a test's budget)")
    args = parser.parse_args()
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    base = selection_overrides(args.task, args.records) + args.extra
    rows = []
    for demos in args.demos:
        bc = run_variant(base, args.runs, demos, "bc", None)
        ccil = run_variant(base, args.runs, demos, "ccil", None)
        factor = round(ccil["optim_steps"][0] / bc["optim_steps"][0])
        matched = run_variant(base, args.runs, demos, "bc", bc["epochs"] * factor)
        rows += [bc, ccil, {**matched, "matched_to": "ccil", "epochs_factor": factor}]
        for r in rows[-3:]:
            print(f"{args.task} demos={demos} {r['method']} epochs={r['epochs']:g} steps={r['optim_steps'][0]}: "
                  f"{r['return_mean']:.1f} (per seed {', '.join(f'{x:.0f}' for x in r['returns'])})")
    write_json(args.out, {"task": args.task, "selection_overrides": base, "rows": rows})
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
