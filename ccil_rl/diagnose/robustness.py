"""Robustness figures for a finished run, from its saved policies and dynamics models (no training).

``python -m ccil_rl.diagnose robustness RUN_DIR --results results/<task>.json [--raw results/raw/<task>]``

For every seed of the results file it loads the run's policies (``seed<N>_<method>.pt``) and dynamics model,
regenerates the seed's labels (deterministic given the model and the seed) and checks that their counts and
distances match the ones recorded when the run was made, then measures what ``robustness.enabled=true``
measures during a run (``ccil_rl.robustness``: label-action error, perturbation and kick sweeps on the
evaluation seeds, label certificates where the truth is reachable). The figures are added to the per-seed
files and to the aggregate results file, all written at the end, so a seed whose labels do not match the
recorded ones stops the command with nothing changed; nothing else in the files changes. With
``--only-certificates`` it adds the label certificates alone, to a run that measured its robustness without them.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
from tqdm import tqdm

from ccil_rl.artifacts import write_json
from ccil_rl.config import config_from_record
from ccil_rl.data.demos import load_demonstrations
from ccil_rl.errors import SavedRunError
from ccil_rl.run.aggregate import aggregate_robustness, certificate_fraction
from ccil_rl.run.robustness import certify_labels, measure_robustness
from ccil_rl.run.stages import generate_labels
from ccil_rl.saved_runs import check_regenerated_labels, load_saved_dynamics, load_saved_policy
from ccil_rl.run.task import make_task
from ccil_rl.training import flush_denormals

COMMAND = "python -m ccil_rl.diagnose robustness"  # noted in the results as what measured the figures


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``RUN_DIR``, the results files to extend, the episodes and ``--only-certificates``."""
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--results", type=Path, required=True, help="the aggregate results file to extend")
    parser.add_argument("--raw", type=Path, default=None, help="folder of its per-seed files (seed<N>.json)")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per level (default: the schema's)")
    parser.add_argument("--only-certificates", action="store_true",
                        help="check the labels against their bounds; leave the recorded robustness figures alone")


def main(args: argparse.Namespace) -> None:
    """Measure every seed of the results file, then write the figures into it (and into ``--raw``)."""
    results = json.loads(args.results.read_text())
    cfg = config_from_record(results["config"])
    cfg.robustness.enabled = True
    if args.episodes is not None:
        cfg.robustness.episodes = args.episodes
    torch.set_num_threads(cfg.threads or torch.get_num_threads())
    flush_denormals()
    task = make_task(cfg)
    demos = load_demonstrations(args.run_dir / "demos.npz")
    per_seed = []
    for seed in tqdm(results["seeds"], desc=f"robustness of {task.name}"):
        seed_file = args.raw / f"seed{seed}.json" if args.raw else None
        seed_result = json.loads(seed_file.read_text()) if seed_file else {"seed": seed}
        labels, model = None, None
        dynamics_file = args.run_dir / f"seed{seed}_dynamics.pt"
        if dynamics_file.exists() and cfg.labels.dynamics == "learned":
            model = load_saved_dynamics(dynamics_file, cfg, task)
            labels, stats = generate_labels(demos, cfg.labels, task, model=model, seed=seed,
                                    error_transitions=cfg.budget.max_label_error_transitions)
            try:
                check_regenerated_labels(results["labels"]["per_seed"][results["seeds"].index(seed)], stats, seed)
            except SavedRunError as err:
                sys.exit(f"error: {err}")
        if args.only_certificates:
            certificate = certify_labels(cfg, task, labels, model, demos)
        else:
            policies = {m: load_saved_policy(args.run_dir / f"seed{seed}_{m}.pt", cfg, task, demos["observation"])
                        for m in results["methods"]}
            seed_result["robustness"], certificate = measure_robustness(
                cfg, task, policies, labels, model, demos, cfg.eval.seed_offset + seed)
        if certificate is not None:
            seed_result.setdefault("labels", {})["certificate"] = certificate
            results["labels"]["per_seed"][results["seeds"].index(seed)]["certificate"] = certificate
        per_seed.append(seed_result)
    if args.only_certificates:
        results["labels"]["certificates_checked_after_the_run"] = f"{COMMAND} --only-certificates"
    else:
        results["robustness"] = aggregate_robustness(per_seed)
        results["robustness"]["measured_after_the_run"] = f"{COMMAND} on the run's saved policies and models"
    fraction = certificate_fraction(results["labels"]["per_seed"])
    if fraction is not None:
        results["labels"]["certificate_within_bound_fraction"] = fraction
    if args.raw:  # written only once every seed has passed its label check
        for seed_result in per_seed:
            write_json(args.raw / f"seed{seed_result['seed']}.json", seed_result)
    write_json(args.results, results)
    print(f"robustness of {len(per_seed)} seeds -> {args.results}")
