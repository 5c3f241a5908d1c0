"""Success of MetaWorld's scripted experts on the eight tasks, over seeded 500-step episodes.

Each task runs ``--episodes`` episodes in batches of ``--batch`` rows (batch ``b`` is ``make_env(batch,
seed + b)``), with the expert's one batched call per step, and records success (at any step, and at the
last step), return, the first success step, env construction time and env steps per second. Results are
merged into ``--out`` per task, so the tasks can be run in separate invocations.

``python benchmarks/metaworld_expert.py [--tasks metaworld_push ...] [--episodes 100] [--batch 25]``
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

from ccil_rl.domains.metaworld import TASKS, success_any_step, success_at_end  # noqa: E402
from ccil_rl.evaluation import episode_returns  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "results" / "experts" / "metaworld.json"


@torch.no_grad()
def measure(name: str, episodes: int, batch: int, seed: int) -> dict:
    task = TASKS[name]
    expert = task.make_expert()
    any_step, at_end, returns, first = [], [], [], []
    build_s = rollout_s = 0.0
    for b, start in enumerate(range(0, episodes, batch)):
        n = min(batch, episodes - start)
        t = time.perf_counter()
        env = task.make_env(n, seed + b)
        build_s += time.perf_counter() - t
        t = time.perf_counter()
        rollout = env.rollout(task.horizon, expert, break_when_any_done=False)
        rollout_s += time.perf_counter() - t
        env.close()
        success = rollout["next", "success"].reshape(rollout.shape) > 0
        any_step += success_any_step(rollout).tolist()
        at_end += success_at_end(rollout).tolist()
        returns += episode_returns(rollout).tolist()
        first += [int(row.nonzero()[0]) + 1 for row in success if row.any()]
    returns_t = torch.tensor(returns)
    return {
        "episodes": episodes,
        "env_seeds": [seed + b for b in range((episodes + batch - 1) // batch)],
        "success_rate": sum(any_step) / episodes,
        "success_rate_at_end": sum(at_end) / episodes,
        "return_mean": float(returns_t.mean()),
        "return_std": float(returns_t.std()) if episodes > 1 else 0.0,
        "first_success_step_mean": sum(first) / len(first) if first else None,
        "env_build_s_per_episode": build_s / episodes,
        "env_steps_per_s": episodes * task.horizon / rollout_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="*", default=sorted(TASKS))
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--batch", type=int, default=25)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    unknown = sorted(set(args.tasks) - set(TASKS))
    if unknown:
        parser.error(f"unknown tasks {unknown}; known: {sorted(TASKS)}")
    torch.set_num_threads(1)
    data = json.loads(args.out.read_text()) if args.out.exists() else {"tasks": {}}
    for name in args.tasks:
        data["tasks"][name] = measure(name, args.episodes, args.batch, args.seed)
        print(name, json.dumps(data["tasks"][name]), flush=True)
    data.update(
        benchmark="metaworld_expert",
        machine=machine(),
        policy="metaworld.policies (scripted), actions clipped to [-1, 1]",
        env="Meta-World/MT1 3.1.1, one env per row seeded row_seed(seed, row), 500-step episodes",
        success="success_rate: MetaWorld's success flag at any step (the tasks' success_fn); "
        "success_rate_at_end: the flag at the last step",
        threads=1,
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    main()
