"""How a finished run's policies fare as the release's evaluation perturbation grows: mean return (and success rate,
where the task has one) per method and seed at each size σ, observations and actions perturbed together as the
task's own evaluation does.

``python scripts/noise_response.py RUN_DIR [--levels 0 0.01 0.03] [--episodes 20] [--mujoco-model v5|d4rl]
[--perturb both|observation|action] [--out FILE]``

Episodes come from env seeds ``eval.seed_offset + seed`` of the run's own config (development runs: 50000+), so the
run's evaluation at its own σ is one of the rows. No training: the policies are the ones the run saved.
``--mujoco-model`` evaluates them on other MuJoCo model files than the run's (``task.mujoco_model``); ``--perturb``
perturbs the observations or the actions alone.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ccil_rl.blocked_evaluation import Block, evaluate_blocks  # noqa: E402
from ccil_rl.run.stages import episode_steps  # noqa: E402
from ccil_rl.run.task import make_task  # noqa: E402
from ccil_rl.saved_runs import load_run_directory, load_saved_policy, saved_seeds  # noqa: E402


def noise_response(run_dir: Path, levels: list[float], episodes: int, mujoco_model: str | None = None,
                   perturb: str = "both") -> dict:
    """Per method, per seed, the mean return at each perturbation size (and the success rate where the task has
    one)."""
    cfg, task, demos = load_run_directory(run_dir)
    if mujoco_model is not None:
        cfg.task.mujoco_model = mujoco_model
        task = make_task(cfg)
    out: dict = {"run_dir": str(run_dir), "task": task.name, "mujoco_model": cfg.task.get("mujoco_model", "v5"),
                 "perturb": perturb, "levels": levels, "episodes": episodes,
                 "run_sigma": [cfg.eval.observation_noise, cfg.eval.action_noise], "methods": {}}
    for method in cfg.methods:
        per_seed, success = {}, {}
        for seed in saved_seeds(run_dir, method):
            # the observations a method's policy standardises on are rebuilt from the saved state, not these
            policy = load_saved_policy(run_dir / f"seed{seed}_{method}.pt", cfg, task, demos["observation"])
            blocks = [Block(policy, level if perturb != "action" else 0.0, level if perturb != "observation" else 0.0)
                      for level in levels]
            figures = evaluate_blocks(task, blocks, episodes=episodes, max_steps=episode_steps(cfg, task),
                                      seed=cfg.eval.seed_offset + seed)
            per_seed[seed] = [f["return_mean"] for f in figures]
            if "success_rate" in figures[0]:
                success[seed] = [f["success_rate"] for f in figures]
        row = {"per_seed": per_seed, "mean": _mean_per_level(per_seed, len(levels))}
        if success:
            row.update(success_per_seed=success, success_rate=_mean_per_level(success, len(levels)))
        out["methods"][method] = row
    return out


def _mean_per_level(per_seed: dict, count: int) -> list[float]:
    return [statistics.fmean(r[i] for r in per_seed.values()) for i in range(count)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--levels", type=float, nargs="+", default=[0.0, 0.01, 0.03])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--mujoco-model", choices=["v5", "d4rl"], default=None)
    parser.add_argument("--perturb", choices=["both", "observation", "action"], default="both")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    result = noise_response(args.run_dir, args.levels, args.episodes, args.mujoco_model, args.perturb)
    text = json.dumps(result, indent=1) + "\n"
    if args.out:
        args.out.write_text(text)
    for method, row in result["methods"].items():
        rates = row.get("success_rate", [None] * len(args.levels))
        print(method, " ".join(f"σ={lv:g}: {m:.0f}" + (f" ({r:.0%})" if r is not None else "")
                               for lv, m, r in zip(args.levels, row["mean"], rates)))


if __name__ == "__main__":
    main()
