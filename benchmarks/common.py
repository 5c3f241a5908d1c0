"""Shared pieces of the benchmark scripts: machine description, timing, memory, JSON output."""
from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Callable

from ccil_rl.run.aggregate import environment_info


logging.getLogger("torchrl").setLevel(logging.WARNING)  # stdout carries the JSON only


def machine() -> dict:
    return {**environment_info(), "cores": os.cpu_count()}


def best_time(fn: Callable[[], object], repeats: int = 3) -> float:
    """Smallest wall time of ``repeats`` calls (the least disturbed one on a shared machine)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def process_mib(field: str = "VmRSS") -> int:
    """A memory figure of this process from ``/proc/self/status`` in MiB: ``VmRSS`` (resident now) or ``VmHWM``
    (its peak so far)."""
    status = Path("/proc/self/status").read_text()
    return int(status.split(f"{field}:")[1].split()[0]) // 1024


def case(name: str, ours: float, reference: float, unit: str, *, higher_is_better: bool) -> dict:
    """A benchmark case; ``ratio`` is ours ÷ reference (throughputs) or cost ÷ reference cost."""
    return {"name": name, "ours": ours, "reference": reference, "unit": unit, "ratio": ours / reference,
            "higher_is_better": higher_is_better}


def emit(benchmark: str, cases: list[dict], **extra) -> None:
    print(json.dumps({"benchmark": benchmark, "machine": machine(), "cases": cases, **extra}, indent=1))
