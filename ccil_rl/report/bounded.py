"""The bounded-scores table: success rate, median return and diverged share per method, for the tasks that
declare divergence (the drones), where a mean return is decided by its worst episode (:mod:`ccil_rl.bounded_scores`).

The figures are pooled over every evaluation episode of every seed, read from the per-seed records in
``results/raw/<name>/``, so results written before the aggregate carried them are scored the same way.
"""
from __future__ import annotations

import json
from pathlib import Path

from ccil_rl.bounded_scores import bounded_scores
from ccil_rl.domains.drone import DIVERGENCE_REWARD
from ccil_rl.report.names import NAMES, data_label, pct, registered, seed_span
from ccil_rl.schema import Results
from ccil_rl.tasks import TASKS


def _seed_records(directory: Path, name: str, seeds: list[int]) -> list[dict]:
    return [json.loads((directory / "raw" / name / f"seed{seed}.json").read_text()) for seed in seeds]


def method_scores(results: Results, records: list[dict], method: str) -> dict:
    """:func:`~ccil_rl.bounded_scores.bounded_scores` of ``method`` (``"expert"`` or a registered method) over the
    per-seed ``records`` of ``results``, with the task's divergence threshold and the run's episode length."""
    task = TASKS[results["task"]]
    steps = task.episode_steps(results["config"]["budget"].get("max_episode_steps"))
    evaluations = [s["expert"] if method == "expert" else s["methods"][method] for s in records
                   if method != "expert" or s.get("expert")]
    return bounded_scores(evaluations, divergence_reward=task.divergence_reward, steps=steps)


def bounded_table(results: dict[str, Results], directory: Path) -> list[str]:
    """One row per results file of a task with a divergence threshold; [] when there is none."""
    lines = []
    for name, r in results.items():
        task = TASKS.get(r["task"])
        if task is None or task.divergence_reward is None or not (directory / "raw" / name).is_dir():
            continue
        records = _seed_records(directory, name, r["seeds"])
        cells = []
        for method in ["expert", *registered(r["methods"])]:
            if method == "expert" and not any(s.get("expert") for s in records):
                continue
            score = method_scores(r, records, method)
            success = "" if score["success_rate"] is None else f"{pct(score['success_rate'])} success, "
            cells.append(f"{NAMES[method]} {success}median {score['return_median']:.4g}, "
                         f"{pct(score['diverged_fraction'])} diverged")
        lines.append(f"- {r['task']} ({data_label(r)}, seeds {seed_span(r['seeds'])}, "
                     f"{records[0]['methods'][registered(r['methods'])[0]]['episodes']} episodes per seed): "
                     + "; ".join(cells) + ".")
    if lines:
        lines.insert(0, f"Pooled over every evaluation episode; an episode diverged when its mean reward per step is "
                        f"below the task's threshold (drones: a mean squared tracking error above "
                        f"{-DIVERGENCE_REWARD:g} m²).")
        lines.insert(1, "")
    return lines
