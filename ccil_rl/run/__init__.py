"""The CCIL pipeline for one task over several seeds: demos → dynamics → labels → policies → evaluation.

:func:`run` writes one JSON per finished seed (``RUN_DIR/seeds/seed<N>.json``) and ``results.json``. A run
killed at any point and started again with the same command continues from the seeds' caches and writes the
same ``results.json`` (:mod:`ccil_rl.run.cache`). Parts: :mod:`~ccil_rl.run.factories` (config → parts),
:mod:`~ccil_rl.run.stages` (the stages), :mod:`~ccil_rl.run.seed` (one seed),
:mod:`~ccil_rl.run.aggregate` (``results.json``).
"""
from __future__ import annotations

import shutil
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from ccil_rl.artifacts import file_lock, hard_link, write_json
from ccil_rl.config import validate_config
from ccil_rl.data import memory
from ccil_rl.data.demos import save_demonstrations
from ccil_rl.errors import ConfigError
from ccil_rl.methods import get_method
from ccil_rl.protocol import check_protocol
from ccil_rl.run.aggregate import aggregate, environment_info, gathered_timings
from ccil_rl.run.cache import SeedCache, load_finished_seed, run_key
from ccil_rl.run.factories import check_logger_backend
from ccil_rl.run.seed import run_seed
from ccil_rl.run.stages import cached_demonstrations
from ccil_rl.run.task import make_task
from ccil_rl.tasks import TASKS, TaskSpec
from ccil_rl.training import subnormals_flushed

__all__ = ["run", "run_seed"]


def run(cfg: DictConfig, run_dir: str | Path, *, wait: bool = True) -> dict | None:
    """Run the pipeline of ``cfg`` in ``run_dir``; return (and write) ``results.json``. Subnormal floats are
    flushed to zero while it runs (:func:`~ccil_rl.training.flush_denormals`) and the setting restored after.
    ``wait=False``: compute only the seeds no other job sharing ``run_dir`` is computing, and return None (writing
    no ``results.json``) when one is still held, so the caller can turn to other work instead of waiting."""
    with subnormals_flushed():
        return _run(cfg, Path(run_dir), wait)


def _run(cfg: DictConfig, run_dir: Path, wait: bool) -> dict | None:
    validate_config(cfg)
    protocol = check_protocol(cfg)  # before anything trains: held-out seeds run the recorded settings only
    task = make_task(cfg)
    if cfg.video and task.animate is None:
        raise ConfigError(f"video: no animation for task '{task.name}' (available for: "
                          f"{', '.join(sorted(n for n, t in TASKS.items() if t.animate is not None))})")
    if cfg.threads is not None:
        torch.set_num_threads(cfg.threads)
    check_writable(run_dir)
    seeds = list(cfg.seeds if cfg.seeds is not None else cfg.budget.seeds)
    check_logger_backend(cfg.logger.backend)
    start = time.perf_counter()
    timings: dict[str, float] = defaultdict(float)

    t = time.perf_counter()
    demo_cache = Path(cfg.shared_cache) if cfg.shared_cache else run_dir / "cache"
    with file_lock(demo_cache / "demos.lock"):
        demos, kept = cached_demonstrations(cfg, task, demo_cache)
        if kept is None or not hard_link(kept, run_dir / "demos.npz"):  # a drone set is 0.5 GB: not twice
            save_demonstrations(demos, run_dir / "demos.npz")
    timings["demos"] = time.perf_counter() - t
    if any(get_method(m).needs_labels for m in cfg.methods):  # before any model trains: labels that cannot be held
        memory.check_labels_fit(memory.label_count(demos.shape[0], cfg.labels), demos["observation"].shape[-1],
                                demos["action"].shape[-1], available=memory.available_memory())
    # finished seeds are reused only for the same config and the very same demonstrations
    digest = run_key(cfg, demos)
    per_seed = finished_seeds(cfg, task, demos, seeds, run_dir, digest, wait=wait)
    if per_seed is None:
        return None
    timings.update(gathered_timings(per_seed))  # the seeds' compute, reused ones included
    timings["total"] = time.perf_counter() - start  # this run's wall-clock: small when every seed was reused
    results = aggregate(cfg, task, seeds, per_seed, demos, dict(timings))
    if protocol is not None:
        results["protocol"] = protocol
    write_json(run_dir / "results.json", results)
    return results


def check_writable(run_dir: Path) -> None:
    """A one-line :class:`ConfigError` when ``run_dir`` cannot be created or written."""
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=run_dir, delete=True)
        probe.close()
    except OSError as err:
        raise ConfigError(f"hydra.run.dir: cannot write to '{run_dir}' ({err.strerror})") from None


def finished_seeds(cfg: DictConfig, task: TaskSpec, demos: TensorDictBase, seeds: list[int], run_dir: Path,
                   digest: str, *, wait: bool = True) -> list[dict] | None:
    """The records of ``seeds``, in their order. A seed another job sharing the run directory is computing is
    left for last and then waited for, so jobs started on the same seeds work on different ones; with
    ``wait=False`` it is looked at once more instead, and None returned while it is still held."""
    records = {seed: finished_seed(cfg, task, demos, seed, run_dir, digest, wait=False) for seed in seeds}
    if not wait:
        records = {seed: record or finished_seed(cfg, task, demos, seed, run_dir, digest, wait=False)
                   for seed, record in records.items()}
        return None if None in records.values() else [records[seed] for seed in seeds]
    return [records[seed] or finished_seed(cfg, task, demos, seed, run_dir, digest) for seed in seeds]


def finished_seed(cfg: DictConfig, task: TaskSpec, demos: TensorDictBase, seed: int, run_dir: Path, digest: str,
                  *, wait: bool = True) -> dict | None:
    """The record of ``seed``: reused from ``seeds/seed<N>.json`` when it was made under run key ``digest``
    (and ``resume`` is on), else computed and written there. ``wait=False``: None when another job holds the
    seed's lock."""
    seed_file = run_dir / "seeds" / f"seed{seed}.json"
    cache = SeedCache(run_dir / "cache" / digest / f"seed{seed}")
    with file_lock(run_dir / "cache" / f"seed{seed}.lock", wait=wait) as held:
        if not held:
            return None
        record = load_finished_seed(seed_file, digest) if cfg.resume else None
        if record is None:
            if not cfg.resume:
                shutil.rmtree(cache.directory, ignore_errors=True)
            record = {"config_hash": digest, **run_seed(cfg, task, demos, seed, run_dir, cache),
                      "environment": environment_info()}
            write_json(seed_file, record)
        cache.clear()
    return record
