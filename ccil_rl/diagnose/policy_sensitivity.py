"""How steep each trained policy is, and how far from the expert's actions, on the expert's states (no training).

``python -m ccil_rl.diagnose policy_sensitivity RUN_DIR [--out results/sensitivity/<task>.json] [--states 5000]``

For every seed whose policies the run saved (``seed<N>_<method>.pt``), on a fixed random subset of the
demonstrations' states ``s``, it measures

- the local Lipschitz figure ``‖∂π/∂s‖₂`` (spectral norm of the policy's Jacobian, raw observation units);
- the executed action's distance from the expert's own action there, ``‖clip(π(s)) − a*‖`` (how well the policy
  fits its demonstrations, which the labels it was also trained on may pull it away from);
- the executed action's change ``‖clip(π(s̃)) − clip(π(s))‖`` under the robustness sweep's observation
  perturbation ``s̃ = (1 − σ)·s + σ·ξ``, ``ξ ~ N(0, I)`` (:func:`ccil_rl.transforms.perturb_observation`, as in
  the sweep), at the sweep's levels (``robustness.levels`` of the run's config).

Where one method loses more return than another under observation noise, these figures say whether its
actions are simply steeper functions of the observation, or further from the expert's to begin with. Prints a
markdown table (means over seeds) and writes the per-seed figures as JSON, merged into an existing file of the
same measurement (so seeds saved in different run directories combine); ``python -m ccil_rl.report`` tabulates
the files in ``results/sensitivity/``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import torch
from torch.func import jacrev, vmap

from ccil_rl.methods import METHOD_NAMES
from ccil_rl.diagnose.records import POLICY_SENSITIVITY
from ccil_rl.measure_cli import add_measurement_arguments, run_measurement
from ccil_rl.saved_runs import load_run_directory, load_saved_policy, run_identity, saved_seeds
from ccil_rl.transforms import perturb_observation


def policy_net(path: Path, cfg, task, observations: torch.Tensor) -> torch.nn.Module:
    """The saved policy's ``observation -> action`` network."""
    return load_saved_policy(path, cfg, task, observations).module.requires_grad_(False)


def sensitivity(net: torch.nn.Module, states: torch.Tensor, levels: list[float], low: torch.Tensor,
                high: torch.Tensor, generator: torch.Generator, expert_actions: torch.Tensor | None = None) -> dict:
    """Mean Jacobian spectral norm and mean executed-action change per noise level over ``states`` (noise drawn
    from ``generator``: seeded by the policy's seed, a seed's figures do not depend on the others), and with
    ``expert_actions`` (the actions taken at ``states``) the executed action's mean distance from them."""
    jacobians = vmap(jacrev(lambda s: net(s.unsqueeze(0)).squeeze(0)))(states)
    figures = {"jacobian_norm_mean": float(torch.linalg.matrix_norm(jacobians, ord=2).mean())}
    with torch.no_grad():
        clean = net(states).clamp(low, high)
        if expert_actions is not None:
            figures["expert_action_error_mean"] = float((clean - expert_actions).norm(dim=-1).mean())
        for sigma in levels:
            moved = (net(perturb_observation(states, sigma, generator)).clamp(low, high) - clean).norm(dim=-1)
            figures[f"action_change_mean@{sigma:g}"] = float(moved.mean())
    return figures


def measure(run_dir: Path, count: int) -> dict:
    """The sensitivity record of every seed of ``run_dir`` with saved policies, on ``count`` expert states."""
    cfg, task, demos = load_run_directory(run_dir)
    levels = [float(x) for x in cfg.robustness.levels if x > 0]
    observations = demos["observation"]
    rows = torch.randperm(observations.shape[0], generator=torch.Generator().manual_seed(0))[:count]
    states, actions = observations[rows], demos["action"][rows]
    seeds = saved_seeds(run_dir, "ccil")
    per_seed = {}
    for seed in seeds:
        per_seed[str(seed)] = {m: sensitivity(policy_net(run_dir / f"seed{seed}_{m}.pt", cfg, task, observations),
                                              states, levels, task.action_low, task.action_high,
                                              torch.Generator().manual_seed(seed), actions)
                               for m in METHOD_NAMES if (run_dir / f"seed{seed}_{m}.pt").exists()}
    return {**run_identity(cfg, task, demos), "states": int(states.shape[0]),
            "observation_levels": levels, "seeds": seeds, "per_seed": per_seed}


def print_record(record: dict) -> None:
    """The record's table: means over its seeds."""
    print(f"{record['task']}: seeds {record['seeds']}, {record['states']} expert states")
    print("\n".join(POLICY_SENSITIVITY.lines(record)))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``RUN_DIR``, ``--out`` and ``--states``."""
    add_measurement_arguments(parser, show=False)
    parser.add_argument("--states", type=int, default=5000, help="expert states sampled (fixed seed 0)")


def main(args: argparse.Namespace) -> None:
    """Measure the run directory and print the table."""
    run_measurement(args, lambda a: measure(a.run_dir, a.states), print_record,
                    same=("task", "run_key", "states", "observation_levels"))
    if args.out:
        print(f"-> {args.out}")
