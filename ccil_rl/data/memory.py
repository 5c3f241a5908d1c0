"""Whether a demonstration set and its labels fit in memory, checked before anything is collected or trained.

Demonstrations are collected ``data.chunk_episodes`` episodes at a time (:func:`~ccil_rl.data.demos.collect_in_chunks`).
A chunk's rollout holds every entry the env writes per step (observations twice, the action, rewards and flags, and
whatever state the env keeps), and cutting it into episodes copies it again: its peak is measured at 2.2–2.6 times
the rollout's own size (``COLLECTION_OVERHEAD``; on drone_hover 1.0–1.2 kB per transition against a rollout of 458
bytes per step and TED rows of 199 bytes). With several chunks the whole set (TED rows) is held beside one chunk's
rollout. A count that would not fit stops at once, in one line, instead of after an hour of collecting.

CCIL's label set is one row per label (its state, action and target state, two errors, two flags, the source
index); while labels are made, filtered and joined to the expert data for training, the peak is measured at
``LABEL_OVERHEAD`` times those rows (drone_hover, 4.8 M DisturbedAction labels: 5.4 GB more at peak than with
0.24 M BackTrack labels, 1.2 kB a label against rows of 202 bytes). A label set that would not fit stops before
the dynamics model is trained.
"""
from __future__ import annotations

from pathlib import Path

from torchrl.envs import EnvBase

from ccil_rl.data.demos import NEXT_KEYS
from ccil_rl.errors import DoesNotFitError
from ccil_rl.labels.labeler import draws_per_transition

COLLECTION_OVERHEAD = 2.6  # peak memory while collecting, over the rollout's bytes (measured on drone_hover)
LABEL_OVERHEAD = 6.0  # peak memory while labelling and training on labels, over the label rows' bytes (drone_hover)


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
    one-line :class:`DoesNotFitError` naming ``field`` when it exceeds ``available`` bytes (no check when None)."""
    if available is not None and need > available:
        raise DoesNotFitError(f"{field}: {count} demonstrations of {steps} steps need about {need / 2**30:.1f} GiB of "
                        f"memory to collect ({count * steps / 1e6:.1f} M transitions), {available / 2**30:.1f} GiB "
                        f"is available; ask for fewer (task.demos or budget.demos)")
    return need


def label_row_bytes(obs_dim: int, action_dim: int) -> int:
    """Bytes of one label row: state, target state and action (float32), label error and distance (float32), the
    converged and accepted flags and the int64 source index."""
    return 4 * (2 * obs_dim + action_dim + 2) + 2 + 8


def label_count(transitions: int, lcfg) -> int:
    """Labels a run makes: one per labelled transition (all, or ``labels.max_transitions``), times
    ``labels.num_draws`` for DisturbedAction."""
    cap = lcfg.get("max_transitions")
    return min(transitions, cap if cap is not None else transitions) * draws_per_transition(lcfg.mode, lcfg.num_draws)


def check_labels_fit(labels: int, obs_dim: int, action_dim: int, *, available: int | None) -> int:
    """The bytes making and training on ``labels`` labels takes at peak; a one-line :class:`DoesNotFitError`
    when they exceed ``available`` bytes (no check when None)."""
    need = int(labels * label_row_bytes(obs_dim, action_dim) * LABEL_OVERHEAD)
    if available is not None and need > available:
        raise DoesNotFitError(f"labels.max_transitions: {labels / 1e6:.1f} M labels need about {need / 2**30:.1f} GiB "
                              f"of memory to make and train on, {available / 2**30:.1f} GiB is available; label a "
                              "sample of the transitions (labels.max_transitions) or make fewer draws (labels.num_draws)")
    return need
