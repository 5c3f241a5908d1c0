"""How a run's policies standardise their inputs, and how large the evaluation's observation noise is in those units.

``python -m ccil_rl.diagnose input_scales RUN_DIR [--out results/input_scales/<task>.json] [--episodes 20]``

A policy divides each observation dimension by the standard deviation of the states it was fitted on
(``policy.obs_scaler_on``). A dimension the demonstrations hold constant gets scale 1 from them; fitted on expert
plus labels, it gets the tiny spread the labels give it, and the evaluation's observation noise there
(``eval.observation_noise``, in raw units) becomes many of the policy's input units in a dimension it never saw
vary. For every seed with saved policies, per method, this reads the policy's own saved scales and gives, over
the dimensions the demonstrations hold constant (standard deviation at most the standardisation's floor, 1e-6)
and over the others: the median scale and the noise in input units (noise / scale; median and largest). With
``--episodes N`` it also plays each policy for N validation episodes (env seeds ``2 · eval.seed_offset + seed``,
as ``label_reach``; never the evaluation seeds), with the evaluation's perturbation and without it, and records
the mean return and success rate of both. An existing ``--out`` file keeps the seeds it holds and this run
directory does not.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import torch
from tqdm import tqdm

from ccil_rl.diagnose.records import INPUT_SCALES
from ccil_rl.errors import SavedRunError
from ccil_rl.evaluation import evaluate_policy
from ccil_rl.measure_cli import add_measurement_arguments, run_measurement
from ccil_rl.methods import METHOD_NAMES
from ccil_rl.modules.normalization import MIN_SCALE
from ccil_rl.run.stages import episode_steps
from ccil_rl.saved_runs import load_run_directory, load_saved_policy, run_identity, saved_seeds


def scale_figures(scale: torch.Tensor, expert_std: torch.Tensor, noise: float) -> dict:
    """The scales of one policy (``scale``) over the dimensions the demonstrations hold constant and the others
    (by ``expert_std``), and the observation noise ``noise`` in those input units."""
    constant = expert_std <= MIN_SCALE  # the standardisation's own rule for a constant dimension
    figures: dict = {"dimensions": int(scale.numel()), "constant_dimensions": int(constant.sum())}
    for name, dims in (("constant", constant), ("varying", ~constant)):
        if dims.any():
            units = noise / scale[dims]
            figures.update({f"{name}_scale_p50": float(scale[dims].median()),
                            f"{name}_noise_units_p50": float(units.median()),
                            f"{name}_noise_units_max": float(units.max())})
    return figures


def play(policy, cfg, task, seed: int, episodes: int) -> dict:
    """Mean return and success rate on ``episodes`` validation episodes, with the evaluation's perturbation and
    without it."""
    figures = {}
    for name, scale in (("perturbed", 1.0), ("clean", 0.0)):
        result = evaluate_policy(task.make_env, policy, episodes=episodes, max_steps=episode_steps(cfg, task),
                                 seed=2 * cfg.eval.seed_offset + seed, success_fn=task.success_fn,
                                 observation_noise=scale * cfg.eval.observation_noise,
                                 action_noise=scale * cfg.eval.action_noise)
        figures[f"return_{name}"] = result["return_mean"]
        figures[f"success_{name}"] = result["success_rate"]
    return figures


def policy_seeds(run_dir: Path, wanted: list[int] | None) -> list[int]:
    """The seeds with a saved policy of any method (a selection's run trains its judge alone), or ``wanted`` when
    each of those has one; a one-line error otherwise."""
    found: set[int] = set()
    for method in METHOD_NAMES:
        try:
            found.update(saved_seeds(run_dir, method))
        except SavedRunError:
            continue
    missing = sorted(set(wanted or []) - found)
    if not found or missing:
        raise SavedRunError(f"no saved seed<N>_<method>.pt policy in {run_dir}" + (f" for seeds {missing}" if missing else ""))
    return sorted(wanted) if wanted else sorted(found)


def measure(args: argparse.Namespace) -> dict:
    """The record of ``args.run_dir``: every seed with saved policies (or ``args.seeds``)."""
    cfg, task, demos = load_run_directory(args.run_dir)
    torch.set_num_threads(cfg.threads or torch.get_num_threads())
    observations = demos["observation"]
    expert_std = observations.std(0)
    seeds = policy_seeds(args.run_dir, args.seeds)
    per_seed = {}
    for seed in tqdm(seeds, desc=f"input scales of {task.name}"):
        figures = {}
        for method in METHOD_NAMES:
            path = args.run_dir / f"seed{seed}_{method}.pt"
            if not path.exists():
                continue
            policy = load_saved_policy(path, cfg, task, observations)
            figures[method] = scale_figures(policy.module.obs_norm.scale, expert_std, cfg.eval.observation_noise)
            if args.episodes:
                figures[method].update(play(policy, cfg, task, seed, args.episodes))
        per_seed[str(seed)] = figures
    return {**run_identity(cfg, task, demos), "observation_noise": cfg.eval.observation_noise,
            "episodes": args.episodes, "seeds": seeds, "per_seed": per_seed}


def print_record(record: dict) -> None:
    """The record's table: means over its seeds."""
    print(f"{record['task']}: seeds {record['seeds']}, observation noise {record['observation_noise']:g}")
    print("\n".join(INPUT_SCALES.lines(record)))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``RUN_DIR``, ``--show``, ``--out``, ``--episodes`` and ``--seeds``."""
    add_measurement_arguments(parser)
    parser.add_argument("--episodes", type=int, default=0,
                        help="validation episodes per policy and seed, with the evaluation's perturbation and without "
                             "(0: the scales alone)")
    parser.add_argument("--seeds", type=int, nargs="+", default=None,
                        help="seeds to measure (default: every seed with a saved policy)")


def main(args: argparse.Namespace) -> None:
    """Measure the run directory (or read the ``--show`` records) and print the table."""
    run_measurement(args, measure, print_record, same=("task", "run_key", "observation_noise", "episodes"))
    if args.out:
        print(f"-> {args.out}")
