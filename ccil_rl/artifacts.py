"""Artefacts on disk: atomic writes, locks for caches shared between jobs, checkpointable generators.

Every file the pipeline writes goes through :func:`atomic_path` (write a temporary file in the same
directory, then rename), so a reader — or a run restarted after a SIGKILL — sees either the old file or
the complete new one, never a torn one.
"""
from __future__ import annotations

import fcntl
import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Sequence

import torch


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it replaces ``path``, on failure it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def hard_link(source: str | os.PathLike, path: str | os.PathLike) -> bool:
    """Make ``path`` a second name of ``source``'s bytes (replacing ``path`` atomically), so a large cached file
    is not stored twice; ``False``, with ``path`` untouched, where the file system cannot link them."""
    try:
        with atomic_path(path) as tmp:
            os.remove(tmp)  # the link takes the temporary name
            os.link(source, tmp)
    except OSError:
        return False
    return True


def write_json(path: str | os.PathLike, data: dict) -> None:
    """Write JSON atomically: a reader never sees a half-written file."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1))


def read_json(path: str | os.PathLike) -> dict | None:
    """The JSON document at ``path``, or None when it is missing or unreadable (a cache miss)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError):
        return None


def merge_seed_record(path: str | os.PathLike, record: dict, same: Sequence[str]) -> dict:
    """Write a per-seed measurement ``record`` (``seeds``, ``per_seed`` keyed by seed) to ``path``, keeping the
    seeds an existing file there holds and ``record`` does not (seeds measured from another run directory of
    the same run); returns what was written. Raises ``ValueError`` if the existing file differs in a ``same`` key."""
    earlier = read_json(path)
    if earlier is not None:
        differing = [key for key in same if earlier.get(key) != record[key]]
        if differing:
            raise ValueError(f"the existing file {path} measured another {', '.join(differing)}")
        per_seed = {**earlier["per_seed"], **record["per_seed"]}
        record = {**record, "seeds": sorted(int(s) for s in per_seed),
                  "per_seed": dict(sorted(per_seed.items(), key=lambda item: int(item[0])))}
    write_json(path, record)
    return record


def save_tensors(path: str | os.PathLike, tensors: dict[str, Any]) -> None:
    """``torch.save`` atomically (state dicts and dicts of tensors)."""
    with atomic_path(path) as tmp:
        torch.save(tensors, tmp)


def load_tensors(path: str | os.PathLike) -> dict[str, Any] | None:
    """A file written by :func:`save_tensors`, loaded without running pickled code; None if missing."""
    path = Path(path)
    if not path.exists():
        return None
    return torch.load(path, weights_only=True)


@contextmanager
def file_lock(path: str | os.PathLike, *, wait: bool = True) -> Iterator[bool]:
    """Hold an exclusive ``flock`` on ``path`` (created if needed) for the duration of the block.

    Jobs that share a run directory take the same lock before computing one cached item, so the second
    job waits and then reuses what the first wrote instead of writing the same files concurrently.
    With ``wait=False`` the block runs at once and is told (``as held``) whether it holds the lock: False when
    another job has it. The lock is released by the kernel if its holder is killed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


class GeneratorStates:
    """The states of some ``torch.Generator`` objects as one checkpointable component.

    The Trainer's checkpoint restores the process-global RNG itself; generators owned by buffer transforms
    (NoiseBC's state noise) need this, so that a resumed run draws the noise an uninterrupted one draws.
    """

    def __init__(self, generators: Sequence[torch.Generator] = ()) -> None:
        self.generators = list(generators)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {f"generator{i}": g.get_state() for i, g in enumerate(self.generators)}

    def load_state_dict(self, state_dict: dict[str, torch.Tensor]) -> None:
        for i, generator in enumerate(self.generators):
            generator.set_state(state_dict[f"generator{i}"])
