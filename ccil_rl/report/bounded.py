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
from ccil_rl.report.names import NAMES, data_label, pct, registered
from ccil_rl.schema import Results
from ccil_rl.tasks import TASKS


def _seed_records(directory: Path, name: str, seeds: list[int]) -> list[dict]:
    return [json.loads((directory / "raw" / name / f"seed{seed}.json").read_text()) for seed in seeds]


def bounded_table(results: dict[str, Results], directory: Path) -> list[str]:
    """One row per results file of a task with a divergence threshold; [] when there is none."""
    lines = []
    for name, r in results.items():
        task = TASKS.get(r["task"])
        if task is None or task.divergence_reward is None or not (directory / "raw" / name).is_dir():
            continue
        records = _seed_records(directory, name, r["seeds"])
        steps = task.episode_steps(r["config"]["budget"].get("max_episode_steps"))
        blocks = {"expert": [s["expert"] for s in records if s.get("expert")],
                  **{m: [s["methods"][m] for s in records] for m in registered(r["methods"])}}
        cells = []
        for method, evaluations in blocks.items():
            if not evaluations:
                continue
            score = bounded_scores(evaluations, divergence_reward=task.divergence_reward, steps=steps)
            success = "" if score["success_rate"] is None else f"{pct(score['success_rate'])} success, "
            cells.append(f"{NAMES[method]} {success}median {score['return_median']:.4g}, "
                         f"{pct(score['diverged_fraction'])} diverged")
        lines.append(f"- {r['task']} ({data_label(r)}, seeds {r['seeds'][0]}–{r['seeds'][-1]}, "
                     f"{records[0]['methods'][registered(r['methods'])[0]]['episodes']} episodes per seed): "
                     + "; ".join(cells) + ".")
    if lines:
        lines.insert(0, f"Pooled over every evaluation episode; an episode diverged when its mean reward per step is "
                        f"below the task's threshold (drones: a mean squared tracking error above "
                        f"{-DIVERGENCE_REWARD:g} m²).")
        lines.insert(1, "")
    return lines
