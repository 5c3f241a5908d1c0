"""Batched F1TENTH throughput (car-steps per second, LiDAR included) against the 20,000 car-steps/s target.

A car-step is one 20 Hz control step: 5 RK4 physics steps with collision checks, the 60-beam scan and the
reward. Cases on one batch of cars driven by the pure-pursuit expert: the bare simulator (``control_step``,
``observe``, ``f1tenth_reward``, no TorchRL) and the TorchRL env rollout (specs, step counting, resets);
plus the TorchRL env on a small batch, the size of an evaluation. ``reference`` is the target, so
``ratio`` is the multiple of it.

``python benchmarks/f1tenth_sim.py [--envs 4096] [--steps 50] [--small 8] [--threads 1]``
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

from ccil_rl.envs.f1tenth import DEFAULT_TRACK, control_step, f1tenth_reward, make_f1tenth_env, observe  # noqa: E402
from ccil_rl.experts.f1tenth import make_f1tenth_expert  # noqa: E402

TARGET = 20_000.0


def _env_rate(n: int, steps: int, expert) -> float:
    env = make_f1tenth_env(n, seed=0)

    @torch.no_grad()
    def rollout():
        env.rollout(steps, expert, break_when_any_done=False)

    return n * steps / best_time(rollout, repeats=2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--small", type=int, default=8)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    n, t = args.envs, args.steps
    expert = make_f1tenth_expert()
    env = make_f1tenth_env(n, seed=0)
    grid = env.base_env.grid
    start = env.reset()["state"]
    pursuit = expert.module

    @torch.no_grad()
    def bare():
        state = start
        for _ in range(t):
            action = pursuit(state)
            nxt, collided = control_step(state, action, grid)
            observe(nxt, grid, collided)
            f1tenth_reward(state, action, nxt, collided)
            state = nxt

    unit = "car-steps/s"
    cases = [
        case(f"bare simulator, {n} cars", n * t / best_time(bare, repeats=2), TARGET, unit, higher_is_better=True),
        case(f"TorchRL env, {n} cars", _env_rate(n, t, expert), TARGET, unit, higher_is_better=True),
        case(f"TorchRL env, {args.small} cars", _env_rate(args.small, t, expert), TARGET, unit, higher_is_better=True),
    ]
    emit("f1tenth_sim", cases, envs=n, steps=t, track=DEFAULT_TRACK, load_average_1min=os.getloadavg()[0],
         target="≥ 20,000 car-steps/s batched, LiDAR included")


if __name__ == "__main__":
    main()
