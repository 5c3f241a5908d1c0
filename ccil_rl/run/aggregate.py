"""A run's ``results.json`` from its per-seed records: per-method means and statistics, the comparisons the
method registry names, label and robustness figures averaged over seeds, timings, the printed table."""
from __future__ import annotations

import platform
from typing import Any

import torch
import torchrl
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase

from ccil_rl.bounded_scores import bounded_scores
from ccil_rl.data.demos import episode_returns
from ccil_rl.methods import comparisons
from ccil_rl.schema import Labels, Results
from ccil_rl.stats import paired_permutation_test, summarize
from ccil_rl.tasks import TaskSpec

RESULTS_VERSION = 1


def environment_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"torch": torch.__version__, "torchrl": torchrl.__version__, "cpu": cpu, "threads": torch.get_num_threads()}


def run_environment(per_seed: list[dict]) -> dict:
    """This machine's versions, plus the CPU each seed ran on where its file recorded it: seeds resumed or
    merged from other machines are valid samples but need not be bit-identical to a rerun here (float kernels differ)."""
    env = environment_info()
    recorded = {str(r["seed"]): r["environment"]["cpu"] for r in per_seed if "environment" in r}
    if recorded:
        env["seed_cpus"] = recorded
    return env


def stage_timings(per_seed: list[dict], field: str = "timings_s") -> dict[str, float]:
    """Per-stage seconds (the seed records' ``field``) summed over seeds (every stage present, 0 where it did not
    run), including seeds reused from earlier runs, so they measure the compute behind the results rather than this
    run's time."""
    timings = dict.fromkeys(("dynamics", "labels", "policies", "evaluation"), 0.0)
    for result in per_seed:
        for key, value in result[field].items():
            timings[key] = timings.get(key, 0.0) + value
    return timings


def cpu_stage_timings(per_seed: list[dict]) -> dict[str, float] | None:
    """Per-stage CPU seconds summed over seeds, with their sum ``seeds_total``; None unless every seed recorded
    them (seeds finished before they were recorded carry wall-clock seconds only)."""
    if not per_seed or any("cpu_timings_s" not in r for r in per_seed):
        return None
    timings = stage_timings(per_seed, "cpu_timings_s")
    timings["seeds_total"] = sum(timings.values())
    return timings


def stage_parts(per_seed: list[dict]) -> dict[str, dict[str, float]]:
    """Seconds of each stage's parts (``stage_parts_s`` of the seed records) summed over seeds."""
    parts: dict[str, dict[str, float]] = {}
    for result in per_seed:
        for stage, seconds in result.get("stage_parts_s", {}).items():
            for part, value in seconds.items():
                parts.setdefault(stage, {}).setdefault(part, 0.0)
                parts[stage][part] += value
    return parts


def gathered_timings(per_seed: list[dict]) -> dict[str, float]:
    """The seeds' stage seconds and their sum ``seeds_total``; ``total`` is ``seeds_total`` too, the right figure
    for results gathered without running anything (a run replaces it with its own wall-clock)."""
    timings = stage_timings(per_seed)
    timings["seeds_total"] = timings["total"] = sum(timings.values())
    return timings


def aggregate_labels(per_seed: list[dict]) -> Labels:
    """The labels over the seeds' records: counts summed, errors averaged, each seed's figures kept."""
    label_rows = [r["labels"] for r in per_seed if "labels" in r]
    if not label_rows:
        return {"generated": 0, "accepted": 0, "label_error_mean": None, "oracle_label_error_mean": None}
    labels: Labels = {
        "generated": sum(r["generated"] for r in label_rows),
        "accepted": sum(r["accepted"] for r in label_rows),
        "label_error_mean": _mean([r["label_error_mean"] for r in label_rows]),
        "oracle_label_error_mean": _mean([r["oracle_label_error_mean"] for r in label_rows]),
        "per_seed": label_rows,
    }
    within = certificate_fraction(label_rows)
    if within is not None:
        labels["certificate_within_bound_fraction"] = within
    return labels


def aggregate(cfg: DictConfig, task: TaskSpec, seeds: list[int], per_seed: list[dict], demos: TensorDictBase,
              timings: dict[str, float]) -> Results:
    """The ``results.json`` document (:class:`ccil_rl.schema.Results`) from per-seed results."""
    methods = {}
    for method in cfg.methods:
        rows = [r["methods"][method] for r in per_seed]
        means = [row["return_mean"] for row in rows]
        success = [row["success_rate"] for row in rows]
        bounded = bounded_scores(rows, divergence_reward=task.divergence_reward,
                                 steps=task.episode_steps(cfg.budget.get("max_episode_steps")))
        methods[method] = {
            "return_mean": float(sum(means) / len(means)),
            "return_std": summarize(means)["std"],
            "success_rate": None if success[0] is None else float(sum(success) / len(success)),
            **_rate_at_end(rows),
            "return_median": bounded["return_median"],
            "diverged_fraction": bounded["diverged_fraction"],
            "return_summary": summarize(means),
            "per_seed": [
                {"seed": r["seed"], "return_mean": row["return_mean"], "success_rate": row["success_rate"],
                 **_rate_at_end([row]), "episodes": row["episodes"], "optim_steps": row["optim_steps"]}
                for r, row in zip(per_seed, rows)
            ],
        }
    compared = {}
    for name, other in comparisons(list(methods)):
        a = [p["return_mean"] for p in methods[name]["per_seed"]]
        b = [p["return_mean"] for p in methods[other]["per_seed"]]
        compared[f"{name}_vs_{other}"] = {
            "mean_difference": float(sum(x - y for x, y in zip(a, b)) / len(a)),
            "wins": int(sum(x > y for x, y in zip(a, b))),
            "seeds": len(a),
            "p_value": paired_permutation_test(a, b),
            "test": "paired sign-flip permutation test over seeds, two-sided",
        }
    labels = aggregate_labels(per_seed)
    return {
        "version": RESULTS_VERSION,
        "task": task.name,
        "seeds": seeds,
        "budget": cfg.budget.name,
        "config": OmegaConf.to_container(cfg, resolve=True),
        "environment": run_environment(per_seed),
        "demonstrations": {"episodes": int(demos["episode"].unique().numel()), "transitions": int(demos.shape[0])},
        "expert": expert_row(per_seed, demos),
        "methods": methods,
        "comparisons": compared,
        "labels": labels,
        "dynamics": [r["dynamics"] for r in per_seed if "dynamics" in r],
        "dynamics_selection": [{"seed": r["seed"], **r["dynamics_selection"]} for r in per_seed if "dynamics_selection" in r],
        "robustness": aggregate_robustness(per_seed),
        "timings_s": timings,
        **({"cpu_timings_s": cpu} if (cpu := cpu_stage_timings(per_seed)) else {}),
        **({"stage_parts_s": parts} if (parts := stage_parts(per_seed)) else {}),
    }


def expert_row(per_seed: list[dict], demos: TensorDictBase) -> dict:
    """The expert's row: its evaluation over the seeds (``source: evaluation``) or, where it was not evaluated
    (no expert, or ``data.evaluate_expert=false``), the demonstrations' own mean episode return
    (``source: demonstrations``, over their own episodes and lengths); None where the data hold no rewards."""
    rows = [r["expert"] for r in per_seed if r["expert"] is not None]
    if rows:
        return {"return_mean": _mean([r["return_mean"] for r in rows]),
                "success_rate": _mean([r["success_rate"] for r in rows if r["success_rate"] is not None]),
                **_rate_at_end(rows), "source": "evaluation"}
    returns = episode_returns(demos)
    if returns is None:
        return {"return_mean": None, "success_rate": None, "source": None}
    return {"return_mean": float(returns.mean()), "success_rate": None, "source": "demonstrations",
            "episodes": int(returns.numel())}


def _rate_at_end(rows: list[dict]) -> dict:
    """``{"success_rate_at_end": mean}`` when every row measured it (tasks with a ``final_success_fn``), else ``{}``."""
    rates = [row.get("success_rate_at_end") for row in rows]
    return {"success_rate_at_end": float(sum(rates) / len(rates))} if rates and None not in rates else {}


def aggregate_robustness(per_seed: list[dict]) -> dict | None:
    """Means over seeds of the per-method robustness figures (None when robustness was not measured)."""
    rows = [r["robustness"] for r in per_seed if r.get("robustness")]
    if not rows:
        return None
    methods = list(rows[0]["perturbation"])
    out: dict[str, Any] = {"label_action_error": None, "label_action_error_caveat": rows[0]["label_action_error_caveat"]}
    if rows[0]["label_action_error"] is not None:
        out["label_action_error"] = {m: _mean([r["label_action_error"][m]["mean"] for r in rows]) for m in methods}
    first = rows[0]["perturbation"][methods[0]]
    out["perturbation"] = {m: {key: (values if key.endswith("_levels") else
                                     [float(sum(col) / len(col)) if None not in col else None
                                      for col in zip(*(r["perturbation"][m][key] for r in rows))])
                               for key, values in first.items()}
                           for m in methods}
    if all(r.get("kicks_per_row") for r in rows):
        out["kicks_per_row"] = True
    out["per_seed"] = [{"seed": r["seed"], **r["robustness"]} for r in per_seed if r.get("robustness")]
    return out


def _mean(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return float(sum(values) / len(values)) if values else None


def certificate_fraction(label_rows: list[dict]) -> float | None:
    """Mean over seeds of the share of labels within their certificate (None when none was measured)."""
    return _mean([r["certificate"]["within_bound_fraction"] for r in label_rows if r.get("certificate")])


def format_table(results: dict) -> str:
    """The results as a small text table (return mean ± std over seeds, success rate)."""
    lines = [
        f"task {results['task']} · budget {results['budget']} · seeds {results['seeds']}",
        f"{'method':<10}{'return (mean ± std over seeds)':>34}{'success':>10}",
    ]
    exp = results["expert"]
    succ = lambda s: "-" if s is None else f"{100 * s:.1f}%"
    expert_cell = "not evaluated" if exp["return_mean"] is None else f"{exp['return_mean']:.2f}"
    if exp.get("source") == "demonstrations":
        expert_cell = f"{expert_cell} (demonstrations' own)"
    lines.append(f"{'expert':<10}{expert_cell:>34}{succ(exp['success_rate']):>10}")
    for name, m in results["methods"].items():
        cell = f"{m['return_mean']:.2f} ± {m['return_std']:.2f}"
        lines.append(f"{name:<10}{cell:>34}{succ(m['success_rate']):>10}")
    for name, c in results["comparisons"].items():
        lines.append(f"{name}: mean difference {c['mean_difference']:+.2f}, wins {c['wins']}/{c['seeds']}, p = {c['p_value']:.3f}")
    lab = results["labels"]
    if lab["generated"]:
        oracle = lab["oracle_label_error_mean"]
        lines.append(
            f"labels: {lab['accepted']}/{lab['generated']} accepted"
            + (f", oracle label error {oracle:.2e}" if oracle is not None else "")
        )
    return "\n".join(lines)
