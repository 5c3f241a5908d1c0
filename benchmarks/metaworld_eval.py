"""MetaWorld evaluation cost with rows lent from the row pool against rows built anew for every evaluation.

A run evaluates the same rows many times (expert, BC, NoiseBC, CCIL, the robustness sweeps); building an MT1
env costs about a second. The case times one evaluation (build the rows, roll out the expert's 500-step
episodes, close) when the rows come back from the pool, against the same evaluation with an empty pool.

``python benchmarks/metaworld_eval.py [--task metaworld_push] [--rows 20] > results/benchmarks/metaworld_eval.json``
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

from ccil_rl.domains.metaworld import TASKS  # noqa: E402
from ccil_rl.envs import metaworld as mw  # noqa: E402


@torch.no_grad()
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="metaworld_push", choices=sorted(TASKS))
    parser.add_argument("--rows", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)
    task = TASKS[args.task]
    expert = task.make_expert()

    def evaluation():
        env = task.make_env(args.rows, 0)
        env.rollout(task.horizon, expert, break_when_any_done=False)
        env.close()

    def built_anew():
        mw.ROW_POOL.clear()
        evaluation()

    evaluation()  # fills the pool
    pooled = best_time(evaluation)
    fresh = best_time(built_anew)
    emit("metaworld_eval", [case("evaluation_with_pooled_rows", pooled, fresh, f"s per {args.rows}-row evaluation",
                                 higher_is_better=False)], task=args.task)


if __name__ == "__main__":
    main()
