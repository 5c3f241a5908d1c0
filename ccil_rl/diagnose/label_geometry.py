"""Where a run's corrective labels sit among the expert's own states, and how steep a policy must be to fit both.

``python -m ccil_rl.diagnose label_geometry RUN_DIR [--out results/label_geometry/<task>.json] [--labels 5000]``

For every seed whose dynamics model the run saved (``seed<N>_dynamics.pt``) it regenerates the seed's labels
(deterministic given the model and the seed; their counts and mean distance must match the ones the run
recorded in ``seeds/seed<N>.json``) and, on a random subset of the accepted ones (seeded by the seed), measures

- which expert state, other than the label's own source ``s*_t``, lies nearest the label's state ``s^G``, and how
  often that is the previous state of the same episode ``s*_{t−1}``;
- the median distances from ``s^G`` to its source and to that nearest other expert state;
- the slope ``‖a^G − a*_j‖ / ‖s^G − s*_j‖`` between the label and that neighbour ``j``: the local Lipschitz
  constant any policy fitting both must reach there, against the same slope between consecutive expert pairs
  ``‖a*_t − a*_{t−1}‖ / ‖s*_t − s*_{t−1}‖`` (the expert data's own steepness).

A BackTrack label keeps the expert's action at a state one model step back, so on smooth trajectories it can land
next to the previous expert state and its different action. Distances are in raw observation units, as in the
``policy_sensitivity`` kind. Prints a markdown table (means over seeds) and writes the per-seed figures,
merged into an existing file of the same run key; ``python -m ccil_rl.report`` tabulates ``results/label_geometry/``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from ccil_rl.diagnose.records import LABEL_GEOMETRY
from ccil_rl.labels.neighbours import nearest_rows
from ccil_rl.measure_cli import add_measurement_arguments, run_measurement
from ccil_rl.saved_runs import load_run_directory, regenerate_saved_labels, run_identity, saved_seeds

QUANTILES = torch.tensor([0.5, 0.9])


def slope_quantiles(action_gap: torch.Tensor, state_gap: torch.Tensor) -> list[float]:
    """Median and 90th percentile of ``action_gap / state_gap`` over pairs of distinct states."""
    distinct = state_gap > 0
    return (action_gap[distinct] / state_gap[distinct]).quantile(QUANTILES).tolist()


def geometry(labels: TensorDictBase, demos: TensorDictBase, count: int, generator: torch.Generator) -> dict:
    """The figures of one seed's accepted labels (``count`` of them at most, drawn with ``generator``)."""
    accepted = labels[labels["accepted"]]
    accepted = accepted[torch.randperm(accepted.shape[0], generator=generator)[:count]]
    states, actions, episode = demos["observation"], demos["action"], demos["episode"]
    source = accepted["source_index"]
    to_other, neighbour = nearest_rows(accepted["observation"], states, exclude=source)
    to_source = (accepted["observation"] - states[source]).norm(dim=-1)
    has_previous = (source > 0) & (episode[(source - 1).clamp(min=0)] == episode[source])
    label_slope = slope_quantiles((accepted["action"] - actions[neighbour]).norm(dim=-1), to_other)
    consecutive = episode[1:] == episode[:-1]
    expert_slope = slope_quantiles((actions[1:] - actions[:-1]).norm(dim=-1)[consecutive],
                                   (states[1:] - states[:-1]).norm(dim=-1)[consecutive])
    return {
        "labels": int(accepted.shape[0]),
        "nearest_is_previous_fraction": float((neighbour == source - 1)[has_previous].float().mean()),
        "distance_to_source_p50": float(to_source.median()),
        "distance_to_nearest_other_p50": float(to_other.median()),
        "label_slope_p50": label_slope[0], "label_slope_p90": label_slope[1],
        "expert_slope_p50": expert_slope[0], "expert_slope_p90": expert_slope[1],
    }


def measure(run_dir: Path, labels_per_seed: int) -> dict:
    """The geometry record of every seed of ``run_dir`` with a saved dynamics model."""
    cfg, task, demos = load_run_directory(run_dir, learned_dynamics=True)
    torch.set_num_threads(cfg.threads or torch.get_num_threads())
    seeds = saved_seeds(run_dir, "dynamics")
    per_seed = {}
    for seed in tqdm(seeds, desc=f"label geometry of {task.name}"):
        labels = regenerate_saved_labels(run_dir, cfg, task, demos, seed)
        per_seed[str(seed)] = geometry(labels, demos, labels_per_seed, torch.Generator().manual_seed(seed))
    return {**run_identity(cfg, task, demos), "label_mode": cfg.labels.mode,
            "labels_per_seed": labels_per_seed, "seeds": seeds, "per_seed": per_seed}


def print_record(record: dict) -> None:
    """The record's table: means over its seeds."""
    print(f"{record['task']}: seeds {record['seeds']}")
    print("\n".join(LABEL_GEOMETRY.lines(record)))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``RUN_DIR``, ``--out`` and ``--labels``."""
    add_measurement_arguments(parser, show=False)
    parser.add_argument("--labels", type=int, default=5000, help="accepted labels measured per seed")


def main(args: argparse.Namespace) -> None:
    """Measure the run directory and print the table."""
    run_measurement(args, lambda a: measure(a.run_dir, a.labels), print_record,
                    same=("task", "run_key", "labels_per_seed"))
    if args.out:
        print(f"-> {args.out}")
