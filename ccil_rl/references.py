"""Reference scores for normalisation: a uniform random policy on the evaluation seeds of a results file.

``python -m ccil_rl.references results/<name>.json [--out FILE]`` (default: ``results/references/<name>.json``)

The random policy runs on exactly the evaluation env seeds (``eval.seed_offset + seed``), episode count and
perturbation of the results file, so ``(score − random) / (expert − random)`` compares like with like.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf
from tensordict.nn import TensorDictModule
from torch import nn

from ccil_rl.evaluation import evaluate_policy
from ccil_rl.artifacts import write_json
from ccil_rl.pipeline import episode_steps
from ccil_rl.tasks import get_task


class UniformActions(nn.Module):
    """Actions drawn uniformly from the box ``[low, high]``, one per row of the observation batch."""

    def __init__(self, low: torch.Tensor, high: torch.Tensor, seed: int):
        super().__init__()
        self.register_buffer("low", low.float())
        self.register_buffer("high", high.float())
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        u = torch.rand(observation.shape[:-1] + self.low.shape, generator=self.generator)
        return self.low + u * (self.high - self.low)


def measure_random_reference(results: dict) -> dict:
    """Mean return of uniformly random actions per evaluation seed of ``results``."""
    cfg = results["config"]
    task = get_task(results["task"])
    episodes = cfg["budget"]["eval_episodes"]
    per_seed = []
    for seed in results["seeds"]:
        eval_seed = cfg["eval"]["seed_offset"] + seed
        policy = TensorDictModule(UniformActions(task.action_low, task.action_high, eval_seed),
                                  ["observation"], ["action"])
        out = evaluate_policy(task.make_env, policy, episodes=episodes, max_steps=episode_steps(OmegaConf.create(cfg), task), seed=eval_seed,
                              success_fn=task.success_fn, observation_noise=cfg["eval"]["observation_noise"],
                              action_noise=cfg["eval"]["action_noise"])
        per_seed.append({"seed": seed, "return_mean": out["return_mean"], "success_rate": out["success_rate"]})
    return {
        "task": results["task"],
        "policy": "uniform random actions in the action box",
        "episodes_per_seed": episodes,
        "return_mean": sum(p["return_mean"] for p in per_seed) / len(per_seed),
        "per_seed": per_seed,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    results = json.loads(args.results.read_text())
    reference = measure_random_reference(results)
    out = args.out or args.results.parent / "references" / args.results.name
    write_json(out, reference)
    print(f"{results['task']}: random policy {reference['return_mean']:.2f} -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
