"""Why do corrective labels help or not? Label coverage and quality against where BC actually drifts.

``python -m ccil_rl.diagnose label_settings --task pendulum_cont --seed 0``

On a development seed (never an evaluation seed) this trains the task's dynamics model and a BC policy with
``budget=default``, then measures

* for several label settings (the task's own, DisturbedAction with larger δ, BackTrack): how many labels are
  accepted, how far they sit from the expert states (the coverage they add) and their oracle error;
* for BC's own rollouts on validation env seeds: how far the visited states are from the nearest expert state.

Distances are in units of the expert data's per-dimension std. Labels can only correct drift of the size they
cover. Writes ``results/diagnostics/<task>.json`` and ``.png``; no evaluation return is used to choose anything.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from ccil_rl.config import compose_config  # noqa: E402
from ccil_rl.data.demos import split_episodes  # noqa: E402
from ccil_rl.labels.neighbours import nearest_rows  # noqa: E402
from ccil_rl.run.stages import generate_labels, prepare_demonstrations, train_dynamics, train_policy  # noqa: E402
from ccil_rl.run.task import make_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def quantiles(x: torch.Tensor) -> dict:
    """Mean and 10th, 50th, 90th and 99th percentiles of ``x``."""
    q = torch.tensor([0.1, 0.5, 0.9, 0.99])
    return {"mean": float(x.mean()), **dict(zip(["p10", "p50", "p90", "p99"], x.float().quantile(q).tolist()))}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The task, development seed, rollouts, demonstrations and output folder."""
    parser.add_argument("--task", default="pendulum_cont")
    parser.add_argument("--seed", type=int, default=0, help="a development seed")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--demos", type=int, default=None, help="cap on the demonstrations (default: the task's count)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "diagnostics")


def main(args: argparse.Namespace) -> None:
    """Train on the development seed, measure, write ``<task>.json`` and ``.png`` and print the medians."""

    overrides = [f"task={args.task}", "budget=default", "progress=false"]
    if args.demos is not None:
        overrides.append(f"budget.demos={args.demos}")
    cfg = compose_config(overrides)
    task = make_task(cfg)
    torch.manual_seed(args.seed)
    demos = prepare_demonstrations(cfg, task)
    scale = demos["observation"].std(0)
    expert_states = demos["observation"] / scale

    train, validation = split_episodes(demos, cfg.data.validation_fraction, args.seed)
    model, dyn = train_dynamics(train, validation, cfg.dynamics, seed=args.seed,
                                max_steps=cfg.budget.max_dynamics_steps, progress=False)

    settings = {"task default": OmegaConf.to_container(cfg.labels)}
    for delta in (1e-3, 1e-2, 1e-1, 3e-1, 1.0):
        settings[f"disturbed_action δ={delta:g}"] = {**settings["task default"], "action_noise": delta, "max_distance": None}
    settings["backtrack explicit"] = {**settings["task default"], "mode": "backtrack", "num_draws": 1, "max_distance": None}
    settings["backtrack newton"] = {**settings["backtrack explicit"], "solver": "newton"}
    label_report, label_distances = {}, {}
    for name, lcfg in settings.items():
        labels, stats = generate_labels(demos, OmegaConf.create(lcfg), task, model=model, seed=args.seed)
        acc = labels[labels["accepted"]]
        report = {"settings": lcfg, **{k: stats[k] for k in ("generated", "accepted", "oracle_label_error_mean", "oracle_label_error_quantiles")}}
        if acc.shape[0]:
            d = ((acc["observation"] - demos["observation"][acc["source_index"]]) / scale).norm(dim=-1)
            report["distance_std_units"] = quantiles(d)
            label_distances[name] = d
        label_report[name] = report

    policy, _ = train_policy("bc", demos, None, cfg, task, seed=args.seed, progress=False)
    env = task.make_env(args.episodes, 2 * cfg.eval.seed_offset + args.seed)
    with torch.no_grad():
        rollout = env.rollout(task.horizon, policy, break_when_any_done=False)
    visited = rollout["observation"].reshape(-1, task.obs_dim) / scale
    drift = nearest_rows(visited, expert_states)[0]
    success = task.success_fn(rollout).float().mean().item() if task.success_fn else None

    out = {
        "task": task.name, "seed": args.seed, "budget": "default", "demonstrations": int(demos["episode"].unique().numel()),
        "dynamics": dyn,
        "labels": label_report,
        "bc_rollouts": {"episodes": args.episodes, "success_rate": success, "drift_std_units": quantiles(drift)},
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{task.name}.json").write_text(json.dumps(out, indent=1))

    fig, ax = plt.subplots(figsize=(7.5, 4))
    bins = torch.logspace(-6, 1, 50).numpy()

    def hist(values: torch.Tensor, label: str, **kw) -> None:
        v = values.clamp(1e-6, 10).numpy()
        ax.hist(v, bins=bins, weights=[1 / len(v)] * len(v), histtype="step", linewidth=1.6, label=label, **kw)

    hist(drift, "BC rollouts: distance to the nearest expert state", color="k")
    for name in ("task default", "disturbed_action δ=0.1", "disturbed_action δ=1", "backtrack newton"):
        if name in label_distances:
            hist(label_distances[name], f"labels ({name}): distance to their expert state")
    ax.set_ylabel("fraction")
    ax.set_xscale("log")
    ax.set_xlabel("distance (units of the expert data's std)")
    ax.set_title(f"{task.name}: coverage of corrective labels vs BC's drift (dev seed {args.seed})")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out / f"{task.name}.png", dpi=110)
    print(json.dumps({k: v.get("distance_std_units", {}).get("p50") for k, v in label_report.items()}, indent=1))
    print("BC drift", out["bc_rollouts"])
