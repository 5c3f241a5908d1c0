"""Where one seed's time goes: the pipeline under cProfile, summarised per stage part and per package.

``python benchmarks/profile_seed.py TASK [OVERRIDE ...] --out results/benchmarks/profile/TASK.json``

Runs one seed of ``TASK`` with robustness on, at short training and few episodes (``SHORT`` below: the point is
which code a stage's seconds are spent in, which does not depend on how many steps or episodes it runs), and
writes: the stage timings and robustness parts the pipeline records, the share of all profiled time spent inside
each package (own time, so each second is counted once: MuJoCo's C step, gymnasium's Python, TorchRL, torch's
kernels, ...), and the functions with the most own time.
"""
from __future__ import annotations

import argparse
import json
import pstats
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

SHORT = ["budget=paper_capped", "seeds=[0]", "budget.max_policy_steps=300", "budget.max_dynamics_steps=300",
         "budget.eval_episodes=10", "budget.validation_episodes=0", "robustness.enabled=true",
         "robustness.episodes=5", "eval.seed_offset=50000", "threads=1", "progress=false", "logger.backend=none"]

# (package, how to recognise a profiled function's file or built-in name), first match wins
PACKAGES = (
    ("mujoco (C)", ("mujoco._functions", "mujoco._rollout", "mujoco.rollout")),
    ("gymnasium", ("gymnasium/",)),
    ("metaworld", ("metaworld/",)),
    ("torchrl", ("torchrl/",)),
    ("tensordict", ("tensordict/",)),
    ("torch kernels", ("torch._C", "<built-in method torch", "<method 'run_backward'", "torch/_ops")),
    ("torch (Python)", ("torch/",)),
    ("numpy", ("numpy",)),
    ("ccil_rl", ("ccil_rl/",)),
)


def package_of(filename: str, name: str) -> str:
    where = f"{filename}:{name}"
    for package, marks in PACKAGES:
        if any(mark in where for mark in marks):
            return package
    return "other (Python, imports)"


def summarise(stats: pstats.Stats, top: int = 15) -> dict:
    """Own time per package (share of the total) and the ``top`` functions by own time."""
    per_package: dict[str, float] = defaultdict(float)
    rows = []
    for (filename, line, name), (_, calls, own, cumulative, _) in stats.stats.items():
        per_package[package_of(filename, name)] += own
        rows.append((own, calls, cumulative, f"{Path(filename).name}:{line}({name})"))
    total = sum(per_package.values())
    rows.sort(reverse=True)
    return {
        "profiled_s": total,
        "own_time_share": {k: round(v / total, 4) for k, v in sorted(per_package.items(), key=lambda kv: -kv[1])},
        "top_functions": [{"function": f, "own_s": round(own, 2), "cumulative_s": round(cum, 2), "calls": calls}
                          for own, calls, cum, f in rows[:top]],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task")
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides (e.g. data=d4rl_paper)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        profile = Path(tmp) / "seed.prof"
        command = [sys.executable, "-m", "cProfile", "-o", str(profile), "-m", "ccil_rl", f"task={args.task}",
                   *SHORT, *args.overrides, f"hydra.run.dir={tmp}/run"]
        subprocess.run(command, check=True, capture_output=True, text=True)
        seed = json.loads((Path(tmp) / "run" / "seeds" / "seed0.json").read_text())
        summary = summarise(pstats.Stats(str(profile)))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({
        "benchmark": "profile_seed", "task": args.task, "overrides": SHORT + args.overrides, "machine": machine(),
        "timings_s": seed["timings_s"], "stage_parts_s": seed.get("stage_parts_s"), **summary}, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
