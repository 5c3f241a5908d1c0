"""How strongly a drone run's learned policies react to position, velocity, attitude and angular velocity, against
the PID expert they imitate: ``python scripts/drone_feedback_gains.py RUN_DIR [RUN_DIR ...] --out FILE``.

The expert is a feedback law: its action moves with the tracking error. A policy that fits the demonstrations'
actions can still ignore the state where, along the demonstrations, the state is a fixed function of the episode
progress τ. For every saved policy of each run (``seed<N>_<method>.pt``) this rolls the expert for ``--episodes``
episodes from the run's evaluation seed range, takes every ``--stride``-th state with its target, and measures per
input group the mean action change ``‖π(s + εe) − π(s)‖ / ε`` over the group's unit directions ``e`` (ε = 1e-3),
for the policy and for the expert at the same states and targets. ``ratio`` is policy ÷ expert: 1 where the
policy has learned the expert's gain, near 0 where it ignores that input. Appends one record per run to ``--out``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from ccil_rl.envs import drone as D
from ccil_rl.saved_runs import load_run_directory, load_saved_policy, saved_seeds

# the inputs the expert reads (its attitude comes from the quaternion; roll-pitch-yaw repeats it for the policy)
GROUPS = {"position": D.POS, "velocity": D.VEL, "quaternion": D.QUAT, "angular velocity": D.ANG_VEL}
STEP = 1e-3


def gain(act, observation: torch.Tensor, columns: slice) -> float:
    """Mean over states and the group's unit directions of ``‖act(s + STEP·e) − act(s)‖ / STEP``."""
    base = act(observation)
    changes = []
    for i in range(columns.start, columns.stop):
        moved = observation.clone()
        moved[:, i] += STEP
        changes.append((act(moved) - base).norm(dim=-1) / STEP)
    return float(torch.stack(changes).mean())


@torch.no_grad()
def measure(run_dir: Path, episodes: int, stride: int) -> dict:
    cfg, task, demos = load_run_directory(run_dir)
    expert = task.make_expert()
    env = task.make_env(episodes, int(cfg.eval.seed_offset))
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(task.horizon, expert, break_when_any_done=False)[:, ::stride].reshape(-1)
    states, targets = rollout["observation"], rollout["target"]

    def expert_action(observation: torch.Tensor) -> torch.Tensor:
        return expert(TensorDict({"observation": observation, "target": targets}, [observation.shape[0]]))["action"]

    figures = {"expert": {name: gain(expert_action, states, cols) for name, cols in GROUPS.items()}}
    for method in cfg.methods:
        for seed in saved_seeds(run_dir, method):
            net = load_saved_policy(run_dir / f"seed{seed}_{method}.pt", cfg, task, demos["observation"]).module
            figures[f"{method} seed {seed}"] = {name: gain(net, states, cols) for name, cols in GROUPS.items()}
    ratios = {key: {name: value / figures["expert"][name] for name, value in row.items()}
              for key, row in figures.items() if key != "expert"}
    return {"run": run_dir.name, "task": task.name, "demonstrations": int(demos["episode"].unique().numel()),
            "observe_progress": bool(cfg.task.get("observe_progress", True)),
            "actuation_noise_rpm": cfg.task.get("actuation_noise_rpm"), "states": int(states.shape[0]),
            "gains": figures, "ratio_to_expert": ratios}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", type=Path, nargs="+")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--stride", type=int, default=20)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    records = json.loads(args.out.read_text()) if args.out.exists() else []
    for run_dir in args.run_dirs:
        record = measure(run_dir, args.episodes, args.stride)
        records = [r for r in records if r["run"] != record["run"]] + [record]
        for key, row in record["ratio_to_expert"].items():
            print(f"{record['run']}: {key}: " + ", ".join(f"{name} {value:.3g}" for name, value in row.items()))
    args.out.write_text(json.dumps(records, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
