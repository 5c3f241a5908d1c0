"""Batched quadrotor throughput (drone-steps per second) against the 100,000 drone-steps/s target.

Three cases on one batch of drones: the bare one-step map (``drone_step``, the task's ``true_dynamics``), the
TorchRL env rolled out with random actions (specs, rewards, gate collisions, step counting) and the same
env driven by the batched PID expert. ``reference`` is the target, so ``ratio`` is the multiple of it.

``python benchmarks/drone_sim.py [--envs 4096] [--steps 240] [--threads 1]``
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

from ccil_rl.envs.drone import drone_step, make_drone_env  # noqa: E402
from ccil_rl.experts.drone import RELEASE_ACTUATION_NOISE_RPM, make_drone_expert  # noqa: E402

TARGET = 100_000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=240)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    n, t = args.envs, args.steps
    env = make_drone_env("flythrough", n, seed=0)
    expert = make_drone_expert(RELEASE_ACTUATION_NOISE_RPM)
    state = env.reset()["observation"]
    hover = torch.zeros(n, 4)

    @torch.no_grad()
    def bare():
        s = state
        for _ in range(t):
            s = drone_step(s, hover)

    @torch.no_grad()
    def random_actions():
        env.rollout(t, break_when_any_done=False)

    @torch.no_grad()
    def with_expert():
        env.rollout(t, expert, break_when_any_done=False)

    rate = lambda fn: n * t / best_time(fn, repeats=3)
    unit = "drone-steps/s"
    cases = [
        case("one-step map (true_dynamics)", rate(bare), TARGET, unit, higher_is_better=True),
        case("TorchRL env, random actions", rate(random_actions), TARGET, unit, higher_is_better=True),
        case("TorchRL env, PID expert", rate(with_expert), TARGET, unit, higher_is_better=True),
    ]
    emit("drone_sim", cases, envs=n, steps=t, target="≥ 100,000 drone-steps/s batched")


if __name__ == "__main__":
    main()
