"""Seconds per named part of a run, summed over calls: the stages of a seed, and the parts of a stage."""
from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager
from typing import Callable, Iterator, TypeVar

T = TypeVar("T")


class StageTimer:
    """``with timer("labels"): ...`` adds the block's wall-clock seconds to ``timer.seconds["labels"]`` and the
    process's CPU seconds over the block (every thread's, so core-seconds) to ``timer.cpu_seconds["labels"]``. CPU
    seconds are what a stage cost: a process paused or sharing its core takes longer, not more of them."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.cpu_seconds: dict[str, float] = defaultdict(float)

    @contextmanager
    def __call__(self, part: str) -> Iterator[None]:
        start, cpu_start = time.perf_counter(), time.process_time()
        try:
            yield
        finally:
            self.seconds[part] += time.perf_counter() - start
            self.cpu_seconds[part] += time.process_time() - cpu_start

    def timed(self, part: str, fn: Callable[..., T]) -> Callable[..., T]:
        """``fn`` with every call's time added to ``part``."""
        def call(*args, **kwargs) -> T:
            with self(part):
                return fn(*args, **kwargs)
        return call
