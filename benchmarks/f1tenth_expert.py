"""The F1TENTH pure-pursuit expert's no-crash rate (target ≥ 95%) and mean return over seeded starts.

All episodes run as one batch of cars from the task's start distribution (a random centreline point,
heading ±15°, lateral offset up to ±20% of the half width). Output is JSON on stdout
(``results/experts/f1tenth.json``).

``python benchmarks/f1tenth_expert.py [--episodes 100] [--seed 0]``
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

from ccil_rl.envs.f1tenth import DEFAULT_TRACK, make_track  # noqa: E402
from ccil_rl.evaluation import evaluate_policy  # noqa: E402
from ccil_rl.experts.f1tenth import LOOKAHEAD, SPEED, TURN_KP  # noqa: E402
from ccil_rl.tasks import get_task  # noqa: E402

RELEASE_EXPERT_RETURN = 3153.37


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    task = get_task("f1tenth")
    start = time.perf_counter()
    out = evaluate_policy(
        task.make_env, task.make_expert(), episodes=args.episodes, max_steps=task.horizon,
        seed=args.seed, success_fn=task.success_fn,
    )
    track = make_track(DEFAULT_TRACK)
    print(json.dumps({
        "benchmark": "f1tenth_expert",
        "machine": machine(),
        "track": {"name": track.name, "length_m": track.length, "half_width_m": track.half_width},
        "expert": {"lookahead_m": LOOKAHEAD, "speed_m_s": SPEED, "turn_kp": TURN_KP},
        "seed": args.seed,
        "episodes": out["episodes"],
        "no_crash_rate": out["success_rate"],
        "return_mean": out["return_mean"],
        "return_std": out["return_std"],
        "release_expert_return": RELEASE_EXPERT_RETURN,
        "wall_s": time.perf_counter() - start,
        "target": "no crash in ≥ 95% of 100 seeded starts",
    }, indent=1))


if __name__ == "__main__":
    main()
