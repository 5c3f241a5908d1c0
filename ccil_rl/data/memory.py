"""Whether a demonstration set fits in memory, checked before anything is collected.

Demonstrations are collected ``data.chunk_episodes`` episodes at a time (:func:`~ccil_rl.data.demos.collect_in_chunks`).
A chunk's rollout holds every entry the env writes per step (observations twice, the action, rewards and flags, and
whatever state the env keeps), and cutting it into episodes copies it again: its peak is measured at 2.2–2.6 times
the rollout's own size (``COLLECTION_OVERHEAD``; on drone_hover 1.0–1.2 kB per transition against a rollout of 458
bytes per step and TED rows of 199 bytes). With several chunks the whole set (TED rows) is held beside one chunk's
rollout. A count that would not fit stops at once, in one line, instead of after an hour of collecting.
"""
from __future__ import annotations

from pathlib import Path

from torchrl.envs import EnvBase

from ccil_rl.data.demos import NEXT_KEYS
from ccil_rl.errors import DataError

COLLECTION_OVERHEAD = 2.6  # peak memory while collecting, over the rollout's bytes (measured on drone_hover)


def rollout_bytes_per_step(env: EnvBase) -> float:
    """Bytes one step of one episode takes in a rollout of ``env``: its spec's placeholder step (every entry a
    step writes, ``next`` included), so nothing is stepped and no random number is drawn."""
    step = env.fake_tensordict()
    return step.bytes() / step.numel()


def transition_bytes(env: EnvBase) -> float:
    """Bytes of one stored demonstration transition (the TED row: observation, action, episode id and the
    ``next`` observation, reward and flags), from the env's spec."""
    step = env.fake_tensordict()
    keys = [key for key in ("observation", "action", *(("next", k) for k in NEXT_KEYS)) if key in step.keys(True)]
    return step.select(*keys).bytes() / step.numel() + 8  # the int64 episode id


def collection_bytes(count: int, steps: int, rollout_bytes: float, stored_bytes: float, chunk_episodes: int) -> int:
    """Peak bytes of collecting ``count`` episodes of ``steps`` steps, ``chunk_episodes`` at a time: one chunk's
    rollout (``COLLECTION_OVERHEAD`` times its ``rollout_bytes`` per step) and, with several chunks, the whole set
    at ``stored_bytes`` per transition."""
    chunk = min(count, chunk_episodes)
    peak = chunk * steps * rollout_bytes * COLLECTION_OVERHEAD
    return int(peak + (count * steps * stored_bytes if count > chunk else 0))


def available_memory() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes (None where the system does not say)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def check_demonstrations_fit(count: int, steps: int, need: int, *, available: int | None,
                             field: str = "task.demos") -> int:
    """``need`` (the bytes collecting ``count`` episodes of ``steps`` steps takes, :func:`collection_bytes`); a
    one-line :class:`DataError` naming ``field`` when it exceeds ``available`` bytes (no check when None)."""
    if available is not None and need > available:
        raise DataError(f"{field}: {count} demonstrations of {steps} steps need about {need / 2**30:.1f} GiB of "
                        f"memory to collect ({count * steps / 1e6:.1f} M transitions), {available / 2**30:.1f} GiB "
                        f"is available; ask for fewer (task.demos or budget.demos)")
    return need
