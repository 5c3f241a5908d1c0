"""How well-posed a run's exact-root labels are: the model's state Jacobian per input dimension, and the roots found.

``python -m ccil_rl.diagnose root_conditioning RUN_DIR [--transitions 4096] [--out results/root_conditioning/<task>.json]``

An exact-root label solves ``s + f̂(s, a*) = s*`` (BackTrack, started at ``s*``). In raw units the model's Jacobian
column of a state dimension is its normalised column divided by the input scaler's standard deviation there, so
a dimension the demonstrations hardly vary (a drone's attitude quaternion) can make ``I + ∂f̂/∂s`` steep and
ill-conditioned, and Newton's or Broyden's steps overshoot. For every seed whose dynamics model the run saved
(``seed<N>_dynamics.pt``), on a fixed random sample of demonstration transitions (seed 0), it measures

- per state dimension, the scaler's standard deviation (with ``dynamics.obs_std_eps``) and the median norm of
  ``∂f̂/∂s``'s column;
- the median spectral norm of ``∂f̂/∂s`` and the median condition number of ``I + ∂f̂/∂s``;
- the share of BackTrack roots Broyden's method finds within the run's ``labels.tolerance`` and
  ``labels.max_iterations``, and the converged labels' median distance from their expert states.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import torch

from ccil_rl.labels.solvers import solve_broyden
from ccil_rl.measure_cli import add_measurement_arguments, run_measurement
from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.saved_runs import load_run_directory, load_saved_dynamics, run_identity, saved_seeds


@torch.no_grad()
def root_conditioning(model: ResidualDynamics, observation: torch.Tensor, action: torch.Tensor, *,
                      tolerance: float, max_iterations: int) -> dict:
    """The figures of the module docstring for ``model`` at the expert pairs ``(observation, action)``."""
    jacobian = model.state_jacobian(observation, action)
    eye = torch.eye(observation.shape[-1], dtype=jacobian.dtype)
    labels, converged, _ = solve_broyden(model.residual, observation.clone(), action, observation,
                                         tolerance=tolerance, max_iterations=max_iterations,
                                         jacobian=model.state_jacobian)
    distance = (labels - observation).norm(dim=-1)[converged]
    return {
        "input_std": [float(s) for s in model.obs_norm.scale],
        "jacobian_column_norm_median": [float(c) for c in jacobian.norm(dim=-2).median(0).values],
        "jacobian_norm_median": float(torch.linalg.matrix_norm(jacobian, ord=2).median()),
        "condition_median": float(torch.linalg.cond(eye + jacobian).median()),
        "converged_fraction": float(converged.double().mean()),
        "label_distance_median": float(distance.median()) if distance.numel() else None,
    }


def measure(run_dir: Path, count: int) -> dict:
    """The record of every seed of ``run_dir`` with a saved dynamics model, on ``count`` expert transitions."""
    cfg, task, demos = load_run_directory(run_dir, learned_dynamics=True)
    rows = torch.randperm(demos.shape[0], generator=torch.Generator().manual_seed(0))[:count]
    observation, action = demos["observation"][rows], demos["action"][rows]
    seeds = saved_seeds(run_dir, "dynamics")
    per_seed = {str(seed): root_conditioning(load_saved_dynamics(run_dir / f"seed{seed}_dynamics.pt", cfg, task),
                                             observation, action, tolerance=cfg.labels.tolerance,
                                             max_iterations=cfg.labels.max_iterations)
                for seed in seeds}
    return {**run_identity(cfg, task, demos), "transitions": int(rows.numel()),
            "dynamics_obs_std_eps": float(cfg.dynamics.obs_std_eps), "seeds": seeds, "per_seed": per_seed}


def report(record: dict) -> None:
    """Per seed: the steepest input dimensions, the Jacobian's size and conditioning, and the roots found."""
    print(f"{record['task']}: BackTrack roots on {record['transitions']} transitions, "
          f"dynamics.obs_std_eps={record['dynamics_obs_std_eps']:g}")
    print("| seed | ‖∂f̂/∂s‖ p50 | cond(I + ∂f̂/∂s) p50 | steepest dimensions (input std: column norm) | roots found | "
          "label distance p50 |")
    print("|---|---|---|---|---|---|")
    for seed, r in record["per_seed"].items():
        steep = sorted(range(len(r["input_std"])), key=lambda i: -r["jacobian_column_norm_median"][i])[:3]
        dims = ", ".join(f"{i} ({r['input_std'][i]:.1e}: {r['jacobian_column_norm_median'][i]:.3g})" for i in steep)
        distance = "–" if r["label_distance_median"] is None else f"{r['label_distance_median']:.3g}"
        print(f"| {seed} | {r['jacobian_norm_median']:.3g} | {r['condition_median']:.3g} | {dims} | "
              f"{100 * r['converged_fraction']:.1f}% | {distance} |")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``RUN_DIR``, ``--out``, ``--show`` and ``--transitions``."""
    add_measurement_arguments(parser)
    parser.add_argument("--transitions", type=int, default=4096, help="demonstration transitions (fixed seed 0)")


def main(args: argparse.Namespace) -> None:
    run_measurement(args, lambda a: measure(a.run_dir, a.transitions), report,
                    same=("task", "data", "run_key", "transitions"))
