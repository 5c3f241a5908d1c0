"""Resident memory of a process that builds and closes batched MetaWorld envs, as a selection's evaluations do.

Each round builds one env of ``--rows`` rows on env seeds no earlier round used (as each development seed's
evaluation does), resets it and closes it; rows go back to the row pool, which keeps at most ``--capacity`` and
destroys the rest. The resident set is printed after each round, before and after glibc's ``malloc_trim(0)``
hands free heap pages back, and once more after the pool is emptied: growth that survives the trim and the
emptied pool is memory no live object holds. Each case is a resident set after the trim against the process's
at the start (lower is better).

``python benchmarks/metaworld_memory.py [--task metaworld_coffee_push] [--rows 100] [--rounds 4] [--capacity 128]
> results/benchmarks/metaworld_memory.json``
"""
from __future__ import annotations

import argparse
import gc
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import case, emit, process_mib  # noqa: E402

from ccil_rl.domains.metaworld import TASKS  # noqa: E402
from ccil_rl.envs import metaworld as mw  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="metaworld_coffee_push", choices=sorted(TASKS))
    parser.add_argument("--rows", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--capacity", type=int, default=mw.ROW_POOL.capacity)
    args = parser.parse_args()
    task = TASKS[args.task]
    mw.ROW_POOL.capacity = args.capacity
    start = process_mib()
    cases, untrimmed = [], []
    for round_ in range(args.rounds):
        env = task.make_env(args.rows, 1000 + round_)
        env.reset()
        env.close()
        del env
        gc.collect()
        untrimmed.append(process_mib())
        mw.return_freed_heap()
        cases.append(case(f"resident_after_round_{round_}", process_mib(), start, "MiB", higher_is_better=False))
    mw.ROW_POOL.clear()
    gc.collect()
    mw.return_freed_heap()
    cases.append(case("resident_with_the_pool_emptied", process_mib(), start, "MiB", higher_is_better=False))
    emit("metaworld_memory", cases, task=args.task, rows=args.rows, capacity=args.capacity,
         resident_before_trim_mib=untrimmed)


if __name__ == "__main__":
    main()
