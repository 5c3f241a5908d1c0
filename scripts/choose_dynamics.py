"""Choose a task's default dynamics model by the theorems' error bound (appendix D.3) on a development seed.

``python scripts/choose_dynamics.py metaworld_push [--seed 0] [--max-steps 400] [override ...]``

For tasks the authors' release has no settings for: the task's demonstrations are split into training and
validation episodes with a development seed (never an evaluation seed), the D.3 sweep (24 sampling-penalty
models and an unconstrained one, each trained for ``--max-steps`` optimiser steps) is ranked by the task's
label-error bound on that split, and the record is written to ``results/selection/<task>.json``. The task's
config then fixes the chosen L̄, λ and σ; no evaluation return is looked at.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from omegaconf import OmegaConf

from ccil_rl.artifacts import write_json
from ccil_rl.config import compose_config
from ccil_rl.data.demos import split_episodes
from ccil_rl.run.stages import cached_demonstrations, train_dynamics
from ccil_rl.run.aggregate import environment_info
from ccil_rl.selection import select_dynamics
from ccil_rl.tasks import get_task

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of the task's config")
    parser.add_argument("--seed", type=int, default=0, help="development seed of the split and of the training")
    parser.add_argument("--max-steps", type=int, default=400, help="optimiser steps per candidate")
    parser.add_argument("--cache", type=Path, default=ROOT / "runs" / "choose_dynamics", help="demonstration cache")
    parser.add_argument("--out", type=Path, default=None, help="default: results/selection/<task>.json")
    args = parser.parse_args()
    cfg = compose_config([f"task={args.task}", "dynamics=bound_selection", "progress=false",
                          f"dynamics.selection.max_steps={args.max_steps}", *args.overrides])
    task = get_task(cfg.task.name)
    args.cache.mkdir(parents=True, exist_ok=True)
    demos, _ = cached_demonstrations(cfg, task, args.cache)
    train, validation = split_episodes(demos, cfg.data.validation_fraction, args.seed)

    def fit(candidate, index):
        return train_dynamics(train, validation, candidate, seed=args.seed, max_steps=args.max_steps, progress=False)

    say = lambda msg: print(f"[{task.name}] {msg}", file=sys.stderr, flush=True)  # noqa: E731
    _, _, record = select_dynamics(train, validation, cfg.dynamics, cfg.labels.mode, fit, say)
    chosen = record["candidates"][record["chosen"]]
    out = args.out or ROOT / "results" / "selection" / f"{task.name}.json"
    write_json(out, {
        "task": task.name, "development_seed": args.seed, "max_steps_per_candidate": args.max_steps,
        "demonstrations": int(demos["episode"].unique().numel()), "transitions": int(demos.shape[0]),
        "chosen": {k: chosen[k] for k in ("continuity", "lipschitz", "penalty_weight", "sampling_sigma") if k in chosen},
        "selection": record, "dynamics_config": OmegaConf.to_container(cfg.dynamics, resolve=True),
        "machine": environment_info(),
    })
    print(f"{task.name}: chose {record['chosen']} {out}")


if __name__ == "__main__":
    main()
