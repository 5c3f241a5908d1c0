"""Whether a demonstration set fits in memory, checked before anything is collected.

Collecting ``count`` episodes rolls them out in one batched env: the rollout holds every entry the env writes
per step (observations twice, the action, rewards and flags, and whatever state the env keeps), and cutting it
into episodes copies it again. The peak is measured at 2.2–2.6 times the rollout's own size
(``COLLECTION_OVERHEAD``; on drone_hover 1.0–1.2 kB per transition against a rollout of 458 bytes per step and
TED rows of 199 bytes). A count that would not fit stops at once, in one line, instead of after an hour of collecting.
"""
from __future__ import annotations

from pathlib import Path

from torchrl.envs import EnvBase

from ccil_rl.errors import DataError

COLLECTION_OVERHEAD = 2.6  # peak memory while collecting, over the rollout's bytes (measured on drone_hover)


def rollout_bytes_per_step(env: EnvBase) -> float:
    """Bytes one step of one episode takes in a rollout of ``env``: its spec's placeholder step (every entry a
    step writes, ``next`` included), so nothing is stepped and no random number is drawn."""
    step = env.fake_tensordict()
    return step.bytes() / step.numel()


def available_memory() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes (None where the system does not say)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def check_demonstrations_fit(count: int, steps: int, bytes_per_step: float, *, available: int | None,
                             field: str = "task.demos") -> int:
    """The bytes collecting ``count`` episodes of ``steps`` steps needs; a one-line :class:`DataError` naming
    ``field`` when that exceeds ``available`` bytes (no check when ``available`` is None)."""
    need = int(count * steps * bytes_per_step * COLLECTION_OVERHEAD)
    if available is not None and need > available:
        raise DataError(f"{field}: {count} demonstrations of {steps} steps need about {need / 2**30:.1f} GiB of "
                        f"memory to collect ({count * steps / 1e6:.1f} M transitions), {available / 2**30:.1f} GiB "
                        f"is available; ask for fewer (task.demos or budget.demos)")
    return need
