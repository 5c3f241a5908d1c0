"""MuJoCo env steps per second: the batched ``MujocoVectorEnv`` against gymnasium's own ``SyncVectorEnv``.

Both are ``make_mujoco_env`` TorchRL envs of ``--rows`` rows, the reference built with ``vector_env=`` gymnasium's
``SyncVectorEnv`` in same-step autoreset mode (the env before batching). Each round rolls both out for ``--steps``
steps through ``env.rollout``, as the evaluations do, under the same seeded uniform random actions: their rollouts
are bit-identical (``same_rollouts``), so both do the same physics, falls and autoresets included, and the ratio
is what the per-env Python costed. Rounds alternate the two, the best of each kept (a busy spell on a shared
machine does not favour one side). One torch thread.

``python benchmarks/mujoco_vector.py [--rows 20] [--steps 100] [--rounds 4] > results/benchmarks/mujoco_vector.json``
"""
from __future__ import annotations

import argparse
import platform
import sys
from functools import partial
from pathlib import Path

import gymnasium as gym
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

from ccil_rl.envs.mujoco import make_mujoco_env  # noqa: E402

TASKS = ("hopper", "ant")
GYMNASIUM = partial(gym.vector.SyncVectorEnv, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def random_rollout(env, steps: int, seed: int):
    """``steps`` steps of ``env`` under seeded uniform actions in [-1, 1]."""
    generator, shape = torch.Generator().manual_seed(seed), env.action_spec.shape
    with torch.no_grad():
        return env.rollout(steps, lambda td: td.set("action", 2 * torch.rand(shape, generator=generator) - 1),
                           break_when_any_done=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=20)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=4)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cases, same = [], {}
    for task in TASKS:
        envs = {"ours": make_mujoco_env(task, args.rows, seed=0),
                "reference": make_mujoco_env(task, args.rows, seed=0, vector_env=GYMNASIUM)}
        ours, reference = (random_rollout(env, args.steps, seed=0) for env in envs.values())
        same[task] = all(torch.equal(ours[key], reference[key]) for key in ours.keys(True, True))
        best = dict.fromkeys(envs, float("inf"))
        for round_ in range(args.rounds):  # interleaved, the same actions for both
            for name, env in envs.items():
                best[name] = min(best[name], best_time(partial(random_rollout, env, args.steps, round_), repeats=1))
        steps = args.rows * args.steps
        cases.append(case(f"{task}_batched_vs_gymnasium", steps / best["ours"], steps / best["reference"],
                          "env steps/s", higher_is_better=True))
    emit("mujoco_vector", cases, rows=args.rows, steps=args.steps, same_rollouts=same, platform=platform.platform(),
         threads=1, note="one torch thread; ratio = batched / gymnasium steps per second, same process, alternating")


if __name__ == "__main__":
    main()
