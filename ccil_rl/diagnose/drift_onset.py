"""When do a run's policies leave the expert's states, and how far are their actions from the expert's there?

``python -m ccil_rl.diagnose drift_onset RUN_DIR --out results/drift_onset/<task>.json [--plot FILE]``;
``--show FILE...`` prints the tables of records written earlier.

Averaged over a whole episode, drift says where the policies end up, not how they got there. For every seed of a
finished run directory this rolls each saved policy, and the task's expert as a reference, out on the validation
env seeds (``2 · eval.seed_offset + seed``, as ``label_reach``; never the evaluation seeds) under the
evaluation's perturbation (``--clean``: without it) for the first ``--steps`` steps and measures, per window of
``--window`` steps (steps of episodes that have ended are left out):

- each visited state's distance to the nearest expert state, in the policies' input units (the expert data's
  per-dimension std; median and 90th percentile), as the policy sees it (with the perturbation, if any);
- the distance between the policy's action and the expert's action at the same state, both clipped to the
  action box (median and 90th percentile), and the size ``‖a‖`` of the policy's own clipped actions;
- the share of episodes that have ended by the window's end.

The expert's row is the reference: how far fresh episodes' states lie from the demonstrations (its action error
is zero by construction). An existing ``--out`` file keeps the seeds it holds and this run directory does not.
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from tensordict import TensorDictBase  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402
from tqdm import tqdm  # noqa: E402

from ccil_rl.errors import SavedRunError  # noqa: E402
from ccil_rl.methods import METHOD_NAMES  # noqa: E402
from ccil_rl.evaluation import alive_steps, perturbed_env  # noqa: E402
from ccil_rl.labels.neighbours import nearest_rows  # noqa: E402
from ccil_rl.measure_cli import add_measurement_arguments, run_measurement  # noqa: E402
from ccil_rl.run.factories import make_policy  # noqa: E402
from ccil_rl.report.names import NAMES  # noqa: E402
from ccil_rl.report.plots import save_figure  # noqa: E402
from ccil_rl.saved_runs import load_run_directory, load_saved_policy, run_identity, saved_seeds  # noqa: E402

ROLES = ("expert", *METHOD_NAMES)
CHUNK = 256  # visited states per exact distance block


def window_figures(per_step: dict[str, torch.Tensor], alive: torch.Tensor, window: int) -> dict:
    """Per window of ``window`` steps of ``[B, T]`` per-step figures (``name -> values``): their median and 90th
    percentile over the steps ``alive`` marks (NaN for a window without any), and the share of rows no longer
    alive at the window's end."""
    keys = [f"{name}_{q}" for name in per_step for q in ("p50", "p90")]
    figures: dict = {"window_start": [], "ended_fraction": [], **{key: [] for key in keys}}
    q = torch.tensor([0.5, 0.9])
    for start in range(0, alive.shape[1], window):
        mask = alive[:, start:start + window]
        figures["window_start"].append(start)
        figures["ended_fraction"].append(float((~mask[:, -1]).float().mean()))
        for name, values in per_step.items():
            kept = values[:, start:start + window][mask]
            p50, p90 = kept.quantile(q).tolist() if kept.numel() else (float("nan"),) * 2
            figures[f"{name}_p50"].append(p50)
            figures[f"{name}_p90"].append(p90)
    return figures


def onset(rollout: TensorDictBase, expert, reference: torch.Tensor, scale: torch.Tensor, low: torch.Tensor,
          high: torch.Tensor, window: int) -> dict:
    """The window figures of one ``[B, T]`` rollout against the expert states ``reference`` (already divided by
    ``scale``, the policies' input units)."""
    states = rollout["observation"]
    with torch.no_grad():
        expert_action = expert(rollout.select(*expert.in_keys).clone())["action"]
        distance = nearest_rows(states.reshape(-1, states.shape[-1]) / scale, reference, chunk=CHUNK)[0]
    action = rollout["action"].clamp(low, high)
    per_step = {"nearest_expert": distance.reshape(states.shape[:-1]),
                "action_error": (action - expert_action.clamp(low, high)).norm(dim=-1),
                "action_size": action.norm(dim=-1)}
    return window_figures(per_step, alive_steps(rollout), window)


def measure(args: argparse.Namespace) -> dict:
    """The onset record of ``args.run_dir`` for ``args.seeds`` (default: every seed with a saved CCIL policy)."""
    cfg, task, demos = load_run_directory(args.run_dir)
    torch.set_num_threads(cfg.threads or torch.get_num_threads())
    seeds = saved_seeds(args.run_dir, "ccil", args.seeds)
    observations = demos["observation"]
    scale = make_policy(cfg, task, observations).module.obs_norm.scale  # the policies' own input units
    reference = observations / scale
    if task.make_expert is None:
        raise SavedRunError(f"drift onset measures against the task's expert; task '{task.name}' has none")
    expert = task.make_expert()
    perturbation = {"observation": 0.0 if args.clean else float(cfg.eval.observation_noise),
                    "action": 0.0 if args.clean else float(cfg.eval.action_noise)}
    per_seed = {}
    for seed in tqdm(seeds, desc=f"drift onset of {task.name}"):
        figures = {}
        for role in ROLES:
            path = args.run_dir / f"seed{seed}_{role}.pt"
            if role != "expert" and not path.exists():
                continue
            policy = expert if role == "expert" else load_saved_policy(path, cfg, task, observations)
            env = perturbed_env(task.make_env, args.episodes, 2 * cfg.eval.seed_offset + seed,
                                observation_noise=perturbation["observation"], action_noise=perturbation["action"])
            with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
                rollout = env.rollout(args.steps, policy, break_when_any_done=False)
            env.close()
            figures[role] = onset(rollout, expert, reference, scale, task.action_low, task.action_high, args.window)
        per_seed[str(seed)] = figures
    return {**run_identity(cfg, task, demos), "episodes": args.episodes, "steps": args.steps, "window": args.window,
            "perturbation": perturbation, "seeds": seeds, "per_seed": per_seed}


def window_starts(record: dict) -> range:
    """The first step of each of the record's windows."""
    return range(0, record["steps"], record["window"])


def mean_curves(record: dict, role: str, key: str) -> list[float]:
    """``key`` per window, averaged over the record's seeds that measured ``role`` (NaN windows left out)."""
    rows = [p[role][key] for p in record["per_seed"].values() if role in p]
    return [statistics.fmean(v for v in column if v == v) if any(v == v for v in column) else float("nan")
            for column in zip(*rows)]


def onset_table(record: dict) -> list[str]:
    """A markdown table per role: the windows' figures, means over the record's seeds."""
    sizes = record["perturbation"]
    perturbation = (f"observation σ {sizes['observation']:g}, action σ {sizes['action']:g}" if any(sizes.values())
                    else "none")
    lines = [f"{record['task']}: seeds {record['seeds']}, {record['episodes']} episodes, perturbation: {perturbation}"]
    for role in ROLES:
        if not any(role in p for p in record["per_seed"].values()):
            continue
        starts = window_starts(record)
        columns = [mean_curves(record, role, key) for key in
                   ("nearest_expert_p50", "nearest_expert_p90", "action_error_p50", "action_error_p90",
                    "action_size_p50", "ended_fraction")]
        lines += ["", f"{NAMES[role]}:",
                  "| steps | nearest expert state p50 / p90 | action error p50 / p90 | action size p50 | ended |",
                  "|---|---|---|---|---|"]
        for i, start in enumerate(starts):
            d50, d90, a50, a90, size, ended = (c[i] for c in columns)
            lines.append(f"| {start}–{min(start + record['window'], record['steps']) - 1} | {d50:.3g} / {d90:.3g} "
                         f"| {a50:.3g} / {a90:.3g} | {size:.3g} | {100 * ended:.0f}% |")
    return lines


def plot_onset(record: dict, path: Path) -> None:
    """Median distance to the nearest expert state, median action error and (dotted) median action size per
    window, one colour per role."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for role in ROLES:
        if not any(role in p for p in record["per_seed"].values()):
            continue
        starts = [s + record["window"] / 2 for s in window_starts(record)]
        line, = axes[0].plot(starts, mean_curves(record, role, "nearest_expert_p50"), label=NAMES[role])
        if role != "expert":
            axes[1].plot(starts, mean_curves(record, role, "action_error_p50"), color=line.get_color(), label=NAMES[role])
        axes[1].plot(starts, mean_curves(record, role, "action_size_p50"), color=line.get_color(), linestyle=":")
    for ax, title in zip(axes, ("distance to the nearest expert state (input units)",
                                "‖a − a_expert‖ (solid), ‖a‖ (dotted)")):
        ax.set_yscale("log")
        ax.set_xlabel("step")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8)
    fig.suptitle(f"{record['task']}: the first {record['steps']} steps (medians, mean over seeds)", fontsize=10)
    save_figure(fig, path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``RUN_DIR``, ``--show``, ``--out`` and the onset's own options."""
    add_measurement_arguments(parser)
    parser.add_argument("--plot", type=Path, default=None, help="PNG of the curves (means over the record's seeds)")
    parser.add_argument("--episodes", type=int, default=10, help="validation episodes per policy and seed")
    parser.add_argument("--steps", type=int, default=120, help="steps from the start of each episode")
    parser.add_argument("--window", type=int, default=12, help="steps per window")
    parser.add_argument("--clean", action="store_true", help="roll out without the evaluation's perturbation")
    parser.add_argument("--seeds", type=int, nargs="+", default=None,
                        help="seeds to measure (default: every seed with a saved CCIL policy)")


def main(args: argparse.Namespace) -> None:
    """Measure the run directory (or read the ``--show`` records), print the tables and draw ``--plot``."""
    if min(args.episodes, args.steps, args.window) < 1:
        sys.exit("error: --episodes, --steps and --window must be at least 1")
    record = run_measurement(args, measure, lambda r: print("\n".join(onset_table(r))),
                             same=("task", "run_key", "episodes", "steps", "window", "perturbation"))
    if record is not None and args.plot:
        plot_onset(record, args.plot)
        print(f"-> {args.plot}")
    if record is not None and args.out:
        print(f"-> {args.out}")
