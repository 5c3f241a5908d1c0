"""How far do a run's corrective labels reach, against the states its policies drift to?

``python -m ccil_rl.diagnose label_reach RUN_DIR --out results/label_reach/<task>.json``; ``--show FILE...`` prints
the tables of records written earlier.

Labels can only correct drift of the size they cover. Per seed of a finished run directory this regenerates
the labels from the saved dynamics model (checked against the recorded ones), rolls every saved policy out on
the validation env seeds (``2 · eval.seed_offset + seed``, as the learning-curve probe; never the evaluation
seeds) under the evaluation's perturbation, and measures, in the policies' own input units (the expert data's
per-dimension std, as the policies standardise their observations):

- the labels' reach: each accepted label's distance to its own expert state (median, 90th percentile);
- each policy's drift: each visited state's distance to the nearest expert state (median, 90th percentile);
- the share of visited states beyond the labels' reach (drift above the labels' 90th percentile), and the share
  nearer to some label than to every expert state (where the labels add coverage the expert data lacks);
- per observation dimension, the median distance of the visited states from the expert data's mean: the size of
  the policy's standardised input, which says in which dimensions the drift lives.

Visited states are the steps up to each episode's end, ``--states`` of them drawn per policy (seeded by the
seed). An existing ``--out`` file keeps the seeds it holds and this run directory does not.
"""
from __future__ import annotations

import argparse

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type
from tqdm import tqdm

from ccil_rl.methods import METHOD_NAMES
from ccil_rl.diagnose.records import LABEL_REACH
from ccil_rl.evaluation import alive_steps, episode_returns, perturbed_env
from ccil_rl.errors import SavedRunError
from ccil_rl.labels.neighbours import nearest_rows
from ccil_rl.measure_cli import add_measurement_arguments, run_measurement
from ccil_rl.run.stages import episode_steps
from ccil_rl.run.factories import make_policy
from ccil_rl.saved_runs import (load_run_directory, load_saved_policy, regenerate_saved_labels, run_identity,
                                saved_seeds)

QUANTILES = torch.tensor([0.5, 0.9])
CHUNK = 256  # visited states per exact distance block (a block against 240,000 labels is 250 MB)


def reach(visited: dict[str, torch.Tensor], expert: torch.Tensor, labels: torch.Tensor,
          label_sources: torch.Tensor) -> dict:
    """The reach figures of one seed, all in the units the states are given in.

    ``visited`` maps a method to the states its rollouts visited; ``expert`` holds the expert states,
    ``labels`` the accepted labels' states and ``label_sources`` the expert state each label was made from.
    """
    label_reach = (labels - label_sources).norm(dim=-1).quantile(QUANTILES).tolist()
    figures: dict = {"labels": int(labels.shape[0]), "label_reach_p50": label_reach[0],
                     "label_reach_p90": label_reach[1], "methods": {}}
    centre = expert.mean(0)
    figures["expert_mean"] = centre.tolist()
    for method, states in visited.items():
        to_expert = nearest_rows(states, expert, chunk=CHUNK)[0]
        to_label = nearest_rows(states, labels, chunk=CHUNK)[0]
        drift = to_expert.quantile(QUANTILES).tolist()
        figures["methods"][method] = {
            "states": int(states.shape[0]), "drift_p50": drift[0], "drift_p90": drift[1],
            "beyond_reach_fraction": float((to_expert > label_reach[1]).float().mean()),
            "nearer_label_fraction": float((to_label < to_expert).float().mean()),
            "input_offset_p50": (states - centre).abs().median(0).values.tolist(),
            "input_median": states.median(0).values.tolist(),
        }
    return figures


def largest_input_offsets(record: dict, count: int = 3) -> list[str]:
    """Per method, the ``count`` observation dimensions with the largest median input offset (mean over seeds):
    the offset in the policies' input units, then, in the observation's own units (times the record's
    ``input_scale``), the offset, the visited states' median and the expert data's mean."""
    scale = torch.tensor(record["input_scale"])
    seeds = [p for p in record["per_seed"].values() if "expert_mean" in p]
    expert = torch.tensor([p["expert_mean"] for p in seeds]).mean(0) * scale if seeds else None
    lines = []
    for method in METHOD_NAMES:
        rows = [p["methods"][method] for p in seeds if method in p["methods"]]
        if rows:
            offset = torch.tensor([r["input_offset_p50"] for r in rows]).mean(0)
            median = torch.tensor([r["input_median"] for r in rows]).mean(0) * scale
            top = offset.argsort(descending=True)[:count].tolist()
            lines.append(f"{method}: largest median input offsets (dimension: offset; in observation units offset, "
                         "visited median, expert mean) " + ", ".join(
                             f"{d}: {offset[d]:.3g}; {offset[d] * scale[d]:.3g}, {median[d]:.3g}, {expert[d]:.3g}"
                             for d in top))
    return lines


def print_record(record: dict, top: int = 3) -> None:
    """The record's reach table and, where it holds them, its ``top`` largest input offsets per method."""
    print(f"{record['task']}: seeds {record['seeds']}")
    print("\n".join(LABEL_REACH.lines(record)))
    if "input_scale" in record:
        print("\n".join(largest_input_offsets(record, top)))


@torch.no_grad()
def visited_states(policy, env, steps: int, count: int, generator: torch.Generator) -> tuple[torch.Tensor, float]:
    """Up to ``count`` finite states ``policy`` visits in ``env`` before each episode ends, and its mean return."""
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(steps, policy, break_when_any_done=False)
    states = rollout["observation"][alive_steps(rollout)]
    states = states[torch.isfinite(states).all(dim=-1)]
    if states.shape[0] > count:
        states = states[torch.randperm(states.shape[0], generator=generator)[:count]]
    return states, float(episode_returns(rollout).mean())


def measure(args: argparse.Namespace) -> dict:
    """The reach record of ``args.run_dir`` for ``args.seeds`` (default: every seed with a saved dynamics model)."""
    cfg, task, demos = load_run_directory(args.run_dir, learned_dynamics=True)
    torch.set_num_threads(cfg.threads or torch.get_num_threads())
    seeds = saved_seeds(args.run_dir, "dynamics", args.seeds)
    observations = demos["observation"]
    scale = make_policy(cfg, task, observations).module.obs_norm.scale  # the policies' own input units
    steps = episode_steps(cfg, task)
    per_seed = {}
    for seed in tqdm(seeds, desc=f"label reach of {task.name}"):
        labels = regenerate_saved_labels(args.run_dir, cfg, task, demos, seed)
        accepted = labels[labels["accepted"]]
        if accepted.shape[0] == 0:
            raise SavedRunError(f"seed {seed} accepted no labels: there is no reach to measure")
        generator = torch.Generator().manual_seed(seed)
        visited, returns = {}, {}
        for method in METHOD_NAMES:
            path = args.run_dir / f"seed{seed}_{method}.pt"
            if not path.exists():
                continue
            env = perturbed_env(task.make_env, args.episodes, 2 * cfg.eval.seed_offset + seed,
                                observation_noise=cfg.eval.observation_noise, action_noise=cfg.eval.action_noise)
            states, returns[method] = visited_states(load_saved_policy(path, cfg, task, observations), env, steps,
                                                     args.states, generator)
            env.close()
            visited[method] = states / scale
        figures = reach(visited, observations / scale, accepted["observation"] / scale,
                        observations[accepted["source_index"]] / scale)
        for method, value in returns.items():
            figures["methods"][method]["validation_return_mean"] = value
        per_seed[str(seed)] = figures
    return {**run_identity(cfg, task, demos), "episodes": args.episodes, "states": args.states,
            "input_scale": scale.tolist(), "seeds": seeds, "per_seed": per_seed}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``RUN_DIR``, ``--show``, ``--out`` and the reach's own options."""
    add_measurement_arguments(parser)
    parser.add_argument("--episodes", type=int, default=10, help="validation episodes per policy and seed")
    parser.add_argument("--states", type=int, default=5000, help="visited states measured per policy and seed")
    parser.add_argument("--top", type=int, default=3, help="observation dimensions listed per method, largest offset first")
    parser.add_argument("--seeds", type=int, nargs="+", default=None,
                        help="seeds to measure (default: every seed with a saved dynamics model)")


def main(args: argparse.Namespace) -> None:
    """Measure the run directory (or read the ``--show`` records) and print the tables."""
    record = run_measurement(args, measure, lambda r: print_record(r, args.top),
                             same=("task", "run_key", "episodes", "states"))
    if record is not None and args.out:
        print(f"-> {args.out}")
