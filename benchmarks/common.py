"""Shared pieces of the benchmark scripts: machine description, timing, JSON output."""
from __future__ import annotations

import json
import platform
import time
from typing import Callable

import torch


def machine() -> dict:
    cpu = platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import os

    return {"cpu": cpu, "cores": os.cpu_count(), "threads": torch.get_num_threads(), "torch": torch.__version__}


def best_time(fn: Callable[[], object], repeats: int = 3) -> float:
    """Smallest wall time of ``repeats`` calls (the least disturbed one on a shared machine)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def case(name: str, ours: float, reference: float, unit: str, *, higher_is_better: bool) -> dict:
    """A benchmark case; ``ratio`` is ours ÷ reference (throughputs) or cost ÷ reference cost."""
    return {"name": name, "ours": ours, "reference": reference, "unit": unit, "ratio": ours / reference,
            "higher_is_better": higher_is_better}


def emit(benchmark: str, cases: list[dict], **extra) -> None:
    print(json.dumps({"benchmark": benchmark, "machine": machine(), "cases": cases, **extra}, indent=1))
