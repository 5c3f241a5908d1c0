"""The drone expert's success rate on each drone task (target ≥ 95%), over seeded batched episodes.

The expert runs as it demonstrates: the DSL-style PID with the release's 0.1 RPM execution noise. Output is
JSON on stdout (``results/experts/drone.json``).

``python benchmarks/drone_expert.py [--episodes 100] [--seed 0]``
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from ccil_rl.evaluation import evaluate_policy  # noqa: E402
from ccil_rl.tasks import get_task  # noqa: E402

TASKS = ("drone_hover", "drone_circle", "drone_flythrough")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = {}
    for name in TASKS:
        task = get_task(name)
        start = time.perf_counter()
        out = evaluate_policy(
            task.make_env, task.make_expert(), episodes=args.episodes, max_steps=task.horizon,
            seed=args.seed, success_fn=task.success_fn,
        )
        results[name] = {
            "success_rate": out["success_rate"],
            "return_mean": out["return_mean"],
            "return_std": out["return_std"],
            "episodes": out["episodes"],
            "wall_s": time.perf_counter() - start,
        }
    print(json.dumps({"benchmark": "drone_expert", "machine": machine(), "seed": args.seed,
                      "target": "success ≥ 95% on each task", "tasks": results}, indent=1))


if __name__ == "__main__":
    main()
