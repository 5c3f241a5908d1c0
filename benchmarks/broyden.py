"""Exact-root labels per second by Broyden's method against Newton's, on a run's own trained dynamics model.

Newton's method takes the model's Jacobian ``∂f̂/∂s`` (one pass per state dimension) at every iterate; Broyden's
(``labels.solver=broyden``) takes it once a label and updates its inverse by rank one after each step, one pass
of the model an iteration. How much that saves depends on how many iterations Newton needs, which a random model
does not show (it is nearly linear: one Newton step), so this benchmark labels a uniform sample of a finished
run's demonstrations with that run's saved model of one seed, with the run's label settings. It records where the
two converge, and on how many labels both converged they end at roots more than 1e-4 apart (a model can have
several roots far from the start); that must stay under 1%. One thread, best of interleaved rounds.

``python benchmarks/broyden.py RUN_DIR [--seed N] [--mode backtrack|disturbed_action] [--transitions 8192]
[--rounds 2]``
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

from ccil_rl.labels.labeler import CorrectiveLabeler  # noqa: E402
from ccil_rl.protocol.record import record_path  # noqa: E402
from ccil_rl.saved_runs import load_run_directory, load_saved_dynamics, saved_seeds  # noqa: E402


def counted(labeler: CorrectiveLabeler, model, data) -> tuple:
    """The labels of ``data`` and how many rows' Jacobians the model was asked for on the way."""
    rows = 0
    jacobian = model.state_jacobian

    def counting(observation, action, *args):
        nonlocal rows
        rows += observation.shape[0]
        return jacobian(observation, action, *args)

    model.state_jacobian = counting
    try:
        return labeler(data), rows
    finally:
        del model.state_jacobian  # the method again


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--seed", type=int, default=None, help="the seed whose saved model labels (default: the first)")
    parser.add_argument("--mode", choices=("backtrack", "disturbed_action"), default=None,
                        help="the label type (default: the run's)")
    parser.add_argument("--transitions", type=int, default=8192)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg, task, demos = load_run_directory(args.run_dir, learned_dynamics=True)
    seed = saved_seeds(args.run_dir, "dynamics", None if args.seed is None else [args.seed])[0]
    model = load_saved_dynamics(args.run_dir / f"seed{seed}_dynamics.pt", cfg, task)
    sample = torch.randperm(demos.shape[0], generator=torch.Generator().manual_seed(0))[:args.transitions]
    data = demos[sample]
    lcfg = cfg.labels
    mode = args.mode or lcfg.mode
    settings = dict(mode=mode, init=lcfg.init, num_draws=lcfg.num_draws, action_noise=lcfg.action_noise,
                    tolerance=lcfg.tolerance, max_iterations=lcfg.max_iterations, estimate_error=False, seed=seed)
    newton = CorrectiveLabeler(model, solver="newton", **settings)
    broyden = CorrectiveLabeler(model, solver="broyden", **settings)
    (a, newton_jacobians), (b, broyden_jacobians) = counted(newton, model, data), counted(broyden, model, data)
    both = a["converged"] & b["converged"]
    apart = (a["observation"] - b["observation"])[both].abs().amax(-1)
    same_root = apart < 1e-4
    assert float(same_root.float().mean()) > 0.99, "Broyden and Newton end at other roots on more than 1% of the labels"
    times = {"newton": [], "broyden": []}
    for _ in range(args.rounds):
        times["newton"].append(best_time(lambda: newton(data), repeats=1))
        times["broyden"].append(best_time(lambda: broyden(data), repeats=1))
    n = data.shape[0]
    labels = a.shape[0]
    row = record_path(cfg).stem  # the task, and its data source where it is not our expert's
    cases = [case(f"{row}_broyden_vs_newton", labels / min(times["broyden"]), labels / min(times["newton"]),
                  "labels/s", higher_is_better=True)]
    emit("broyden", cases, task=task.name, data=cfg.data.source, seed=seed, transitions=n, mode=mode,
         converged={"newton": float(a["converged"].float().mean()), "broyden": float(b["converged"].float().mean()),
                    "newton_only": int((a["converged"] & ~b["converged"]).sum()),
                    "broyden_only": int((b["converged"] & ~a["converged"]).sum())},
         other_root=int((~same_root).sum()), max_abs_difference_same_root=float(apart[same_root].max()),
         labels=labels, jacobians_per_label={"newton": newton_jacobians / labels, "broyden": broyden_jacobians / labels},
         mean_label_distance=float(a["distance"][a["converged"]].mean()),
         model=f"ResidualDynamics({task.obs_dim}, {task.action_dim}, {'x'.join(map(str, cfg.dynamics.hidden))})")


if __name__ == "__main__":
    main()
