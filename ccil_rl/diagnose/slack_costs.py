"""What a slack dynamics model keeps: its keep-weights, and the per-sample costs they answer to, against β.

``python -m ccil_rl.diagnose slack_costs RUN_DIR --checkpoints DIR --out results/slack_costs/<task>.json``

The slack (paper Eq. 3) drops a transition when its cost ``‖g(x) − t‖² + λ·violation`` (squared error summed over
the residual's dimensions, in the network's normalised units) exceeds β. RUN_DIR is a run with
``dynamics.continuity.name=slack`` (its config and demonstrations); DIR holds the dynamics stage's Trainer
checkpoints as ``seed<N>/dynamics`` (the slack network lives only there: a selection's shared cache
``runs/selection/<task>/shared/dynamics-<key>/`` keeps them). Per seed, on ``--transitions`` demonstration
transitions drawn by the seed:

- the share kept (``w > 0.5``) and the keep-weights' quantiles;
- the quantiles of the summed squared error and of ``λ·violation``, beside β;
- per residual dimension, the share of its variance the model leaves unexplained (normalised mean squared
  error; 1 is no better than the mean; None for a dimension the data holds constant), which says whether the
  costs come from dimensions the model cannot predict.
"""
from __future__ import annotations

import argparse
import re
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.checkpoint import Checkpoint

from ccil_rl.errors import SavedRunError
from ccil_rl.measure_cli import add_measurement_arguments, run_measurement
from ccil_rl.labels.labeler import sampled_transitions
from ccil_rl.objectives.continuity import LipschitzPenalty
from ccil_rl.objectives.dynamics import DynamicsLoss
from ccil_rl.run.factories import make_dynamics_training
from ccil_rl.saved_runs import load_run_directory, run_identity

QUANTILES = (0.1, 0.5, 0.9)
CONSTANT_VARIANCE = 1e-10  # a residual dimension the data holds constant: no variance to explain (None)


def _quantiles(values: torch.Tensor) -> dict[str, float]:
    q = torch.quantile(values.double(), torch.tensor(QUANTILES, dtype=torch.float64))
    return {f"p{round(100 * p)}": float(v) for p, v in zip(QUANTILES, q)}


def transition_sample(demos: TensorDictBase, count: int, seed: int) -> TensorDictBase:
    """``count`` demonstration transitions (all of them when there are fewer), drawn without replacement by ``seed``."""
    rows = sampled_transitions(demos.shape[0], count, seed)
    return (demos if rows is None else demos[rows]).select("observation", "action", ("next", "observation"))


def trained_slack_loss(checkpoint: Path, transitions: TensorDictBase, dynamics_cfg) -> DynamicsLoss:
    """The slack :class:`DynamicsLoss` of ``dynamics_cfg`` with the state its Trainer saved at ``checkpoint``."""
    _, loss, _ = make_dynamics_training(transitions, dynamics_cfg)
    if not Checkpoint.is_checkpoint(checkpoint):
        raise SavedRunError(f"{checkpoint} is not a Trainer checkpoint")
    result = Checkpoint().register("loss_module", loss).load(checkpoint, components=["loss_module"])
    if "loss_module" not in result.loaded:
        raise SavedRunError(f"{checkpoint} holds no loss_module to restore ({result.incompatible or 'missing'})")
    return loss


@torch.no_grad()
def slack_costs(loss: DynamicsLoss, transitions: TensorDictBase) -> dict:
    """The keep-weights of ``loss``'s slack on ``transitions`` and the costs they answer to (module docstring)."""
    option, model = loss.continuity, loss.model
    weights = loss.keep_weights(transitions)
    x = model.normalized_inputs(transitions["observation"], transitions["action"])
    target = model.normalized_residual(transitions["observation"], transitions["next", "observation"])
    prediction = model.net(x)
    squared_error = (prediction - target).pow(2)
    penalty = option.penalty
    if isinstance(penalty, LipschitzPenalty):
        weighted_violation = penalty.weight * penalty.violation(model.net, x, prediction)
    else:
        weighted_violation = torch.zeros_like(weights)
    cost = squared_error.sum(-1) + weighted_violation
    variance = target.var(0, unbiased=False)
    unexplained = [None if v < CONSTANT_VARIANCE else float(e / v) for e, v in zip(squared_error.mean(0), variance)]
    return {"beta": float(option.cost), "transitions": transitions.shape[0],
            "kept_fraction": float((weights > 0.5).double().mean()), "keep_weight": _quantiles(weights),
            "squared_error": _quantiles(squared_error.sum(-1)), "weighted_violation": _quantiles(weighted_violation),
            "cost_above_beta_fraction": float((cost > option.cost).double().mean()),
            "unexplained_variance": unexplained}


def checkpoint_seeds(directory: Path) -> list[int]:
    """The seeds whose dynamics Trainer checkpoint ``directory`` holds (``seed<N>/dynamics``); an error without any."""
    seeds = sorted(int(m.group(1)) for p in Path(directory).glob("seed*/dynamics")
                   if (m := re.fullmatch(r"seed(\d+)", p.parent.name)))
    if not seeds:
        raise SavedRunError(f"no seed<N>/dynamics checkpoint in {directory}")
    return seeds


def measure(args: argparse.Namespace) -> dict:
    cfg, task, demos = load_run_directory(args.run_dir)
    if cfg.dynamics.continuity.name != "slack":
        raise SavedRunError(f"the run's dynamics.continuity.name is {cfg.dynamics.continuity.name}, not slack")
    per_seed = {}
    for seed in checkpoint_seeds(args.checkpoints):
        transitions = transition_sample(demos, args.transitions, seed)
        loss = trained_slack_loss(args.checkpoints / f"seed{seed}" / "dynamics", transitions, cfg.dynamics)
        per_seed[str(seed)] = slack_costs(loss, transitions)
    return {**run_identity(cfg, task, demos), "seeds": sorted(int(s) for s in per_seed), "per_seed": per_seed}


def report(record: dict) -> None:
    print(f"{record['task']} ({record['data']}): slack keep-weights and costs")
    print("| seed | β | kept | w p50 | squared error p10 / p50 / p90 | λ·violation p50 | cost > β | "
          "varying residual dims with unexplained variance > 0.5 |")
    print("|---|---|---|---|---|---|---|---|")
    for seed, r in record["per_seed"].items():
        e = r["squared_error"]
        varying = [v for v in r["unexplained_variance"] if v is not None]
        poorly = sum(v > 0.5 for v in varying)
        print(f"| {seed} | {r['beta']:g} | {100 * r['kept_fraction']:.1f}% | {r['keep_weight']['p50']:.2g} | "
              f"{e['p10']:.3g} / {e['p50']:.3g} / {e['p90']:.3g} | {r['weighted_violation']['p50']:.3g} | "
              f"{100 * r['cost_above_beta_fraction']:.1f}% | {poorly}/{len(varying)} |")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``RUN_DIR``, ``--checkpoints``, ``--transitions``, ``--out``, ``--show``."""
    add_measurement_arguments(parser)
    parser.add_argument("--checkpoints", type=Path, default=None,
                        help="folder of seed<N>/dynamics Trainer checkpoints (a selection's shared-cache dynamics-<key>/)")
    parser.add_argument("--transitions", type=int, default=10_000, help="demonstration transitions per seed")


def main(args: argparse.Namespace) -> None:
    if args.run_dir is not None and args.checkpoints is None:
        raise SystemExit("error: --checkpoints DIR is required with RUN_DIR")
    run_measurement(args, measure, report, same=("task", "data", "run_key"))
