"""Resident memory of a process that builds and closes batched MetaWorld envs, as a selection's evaluations do.

Each round builds one env of ``--rows`` rows on env seeds no earlier round used (as each development seed's
evaluation does), resets it and closes it; rows go back to the row pool, which keeps at most ``--capacity`` and
destroys the rest. The resident set is printed after each round, before and after glibc's ``malloc_trim(0)``
hands free heap pages back, and once more after the pool is emptied: growth that survives the trim and the
emptied pool is memory no live object holds.

``python benchmarks/metaworld_memory.py [--task metaworld_coffee_push] [--rows 100] [--rounds 4] [--capacity 128]``
"""
from __future__ import annotations

import argparse
import ctypes
import gc
from pathlib import Path

from ccil_rl.domains.metaworld import TASKS
from ccil_rl.envs import metaworld as mw


def resident_mib() -> int:
    """The process's resident set (``VmRSS``) in MiB."""
    status = Path("/proc/self/status").read_text()
    return int(status.split("VmRSS:")[1].split()[0]) // 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="metaworld_coffee_push", choices=sorted(TASKS))
    parser.add_argument("--rows", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--capacity", type=int, default=mw.ROW_POOL.capacity)
    args = parser.parse_args()
    libc = ctypes.CDLL("libc.so.6")
    task = TASKS[args.task]
    mw.ROW_POOL.capacity = args.capacity
    print(f"start: {resident_mib()} MiB")
    for round_ in range(args.rounds):
        env = task.make_env(args.rows, 1000 + round_)
        env.reset()
        env.close()
        del env
        gc.collect()
        before = resident_mib()
        libc.malloc_trim(0)
        print(f"round {round_}: {before} MiB, {resident_mib()} MiB after malloc_trim; {len(mw.ROW_POOL)} rows pooled")
    mw.ROW_POOL.clear()
    gc.collect()
    libc.malloc_trim(0)
    print(f"pool emptied: {resident_mib()} MiB")


if __name__ == "__main__":
    main()
