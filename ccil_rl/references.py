"""Reference scores for normalisation: a uniform random policy on the evaluation seeds of a results file.

``python -m ccil_rl.references results/<name>.json [--out FILE] [--seeds S ...]`` (default:
``results/references/<name>.json``). With ``--seeds`` only those seeds are measured and merged into ``FILE``
(under a lock), so seeds can run as separate processes, each holding only its own envs; until every seed of
the results file is in, ``FILE`` lists the missing ones and the report does not normalise with it.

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

from ccil_rl.config import config_from_record
from ccil_rl.evaluation import evaluate_policy
from ccil_rl.artifacts import file_lock, read_json, write_json
from ccil_rl.run.stages import episode_steps
from ccil_rl.run.task import make_task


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


def measure_random_reference(results: dict, seeds: list[int] | None = None) -> dict:
    """Mean return of uniformly random actions per evaluation seed of ``results`` (or of ``seeds`` among them)."""
    cfg = results["config"]
    task = make_task(config_from_record(cfg))
    episodes = cfg["budget"]["eval_episodes"]
    per_seed = []
    for seed in seeds if seeds is not None else results["seeds"]:
        eval_seed = cfg["eval"]["seed_offset"] + seed
        policy = TensorDictModule(UniformActions(task.action_low, task.action_high, eval_seed),
                                  ["observation"], ["action"])
        out = evaluate_policy(task.make_env, policy, episodes=episodes, max_steps=episode_steps(OmegaConf.create(cfg), task), seed=eval_seed,
                              success_fn=task.success_fn, observation_noise=cfg["eval"]["observation_noise"],
                              action_noise=cfg["eval"]["action_noise"])
        per_seed.append({"seed": seed, "return_mean": out["return_mean"], "success_rate": out["success_rate"]})
    return reference_document(results, per_seed)


def reference_document(results: dict, per_seed: list[dict]) -> dict:
    """The reference file's content from per-seed rows, in the results file's seed order."""
    rows = sorted(per_seed, key=lambda p: results["seeds"].index(p["seed"]))
    document = {
        "task": results["task"],
        "policy": "uniform random actions in the action box",
        "episodes_per_seed": results["config"]["budget"]["eval_episodes"],
        "return_mean": sum(p["return_mean"] for p in rows) / len(rows),
        "per_seed": rows,
    }
    measured = {p["seed"] for p in rows}
    missing = [s for s in results["seeds"] if s not in measured]
    return {**document, "seeds_missing": missing} if missing else document


def merge_into(path: Path, results: dict, measured: dict) -> dict:
    """``measured``'s seeds added to (or replacing) those already in the reference file at ``path``."""
    with file_lock(path.with_name(path.name + ".lock")):
        rows = {p["seed"]: p for p in (read_json(path) or {}).get("per_seed", [])}
        rows.update({p["seed"]: p for p in measured["per_seed"]})
        document = reference_document(results, list(rows.values()))
        write_json(path, document)
    return document


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="measure these seeds and merge them into --out")
    args = parser.parse_args(argv)
    results = json.loads(args.results.read_text())
    unknown = sorted(set(args.seeds or ()) - set(results["seeds"]))
    if unknown:
        print(f"error: --seeds: {unknown} are not seeds of {args.results} ({results['seeds']})", file=sys.stderr)
        return 2
    out = args.out or args.results.parent / "references" / args.results.name
    if args.seeds is None:
        reference = measure_random_reference(results)
        write_json(out, reference)
    else:
        reference = merge_into(out, results, measure_random_reference(results, args.seeds))
    missing = f" ({len(reference['seeds_missing'])} seeds still missing)" if reference.get("seeds_missing") else ""
    print(f"{results['task']}: random policy {reference['return_mean']:.2f} -> {out}{missing}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
