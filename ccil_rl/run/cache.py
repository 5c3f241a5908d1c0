"""Per-seed caching: the config hash and run key that finished results are filed under, and a seed's cache of
intermediate artefacts, so a run killed at any point and started again with the same command continues where
it stopped and writes the same ``results.json``.

Everything a seed computes lives under ``RUN_DIR/cache/<config hash>-<demos fingerprint>/seed<N>/`` until the
seed is finished — Trainer checkpoints of the dynamics models and policies, the labels, each evaluation; a
changed config gets another key and never sees a stale artefact. Jobs that share a run directory take a file
lock per seed (:func:`~ccil_rl.artifacts.file_lock`).
"""
from __future__ import annotations

import hashlib
import json
import shutil
from contextlib import nullcontext
from pathlib import Path
from typing import Callable, ContextManager

from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase

from ccil_rl.artifacts import file_lock, load_tensors, read_json, save_tensors, write_json
from ccil_rl.config import Config
from ccil_rl.config_fields import CURRENT, walk
from ccil_rl.data.demos import fingerprint


def short_hash(document: dict) -> str:
    """16 hex digits of the SHA-256 of a JSON document (keys sorted): a key for cached artefacts."""
    return hashlib.sha256(json.dumps(document, sort_keys=True).encode()).hexdigest()[:16]


def config_hash(cfg: DictConfig) -> str:
    """The hash of the config fields that change results, as the schema declares them: fields (and groups) with
    ``affects_results=False`` are left out, and so is a field added later while it has its ``earlier`` value,
    so finished seeds of runs from before it existed stay valid."""
    container = OmegaConf.to_container(cfg, resolve=True)
    for entry in walk(Config):
        *parents, key = entry.path.split(".")
        node = _node(container, parents)
        if node is None:
            continue
        at_earlier = entry.earlier is not CURRENT and node.get(key, entry.earlier) == entry.earlier
        if not entry.affects_results or at_earlier:
            node.pop(key, None)
    return short_hash(container)


def _node(container: dict, keys: list[str]) -> dict | None:
    """``container[k1][k2]…``, or None where a key is missing."""
    for key in keys:
        container = container.get(key)
        if not isinstance(container, dict):
            return None
    return container


def run_key(cfg: DictConfig, demos: TensorDictBase) -> str:
    """``<config hash>-<demos fingerprint>``: what a finished seed's cache is keyed by."""
    return f"{config_hash(cfg)}-{fingerprint(demos)}"


def load_finished_seed(path: Path, digest: str) -> dict | None:
    """A finished seed's record, if it was made under run key ``digest``."""
    data = read_json(path)
    return data if data is not None and data.get("config_hash") == digest else None


class SeedCache:
    """One seed's intermediate artefacts in ``directory`` (or nothing cached when ``directory`` is None)."""

    def __init__(self, directory: Path | None) -> None:
        self.directory = directory

    def path(self, name: str) -> Path | None:
        """Where an artefact (or a Trainer's checkpoints) named ``name`` lives; None without a cache."""
        return self.directory / name if self.directory is not None else None

    def get_or_compute_json(self, name: str, compute: Callable[[], dict]) -> dict:
        """The JSON document stored as ``name``, or ``compute()`` stored there."""
        path = self.path(f"{name}.json")
        stored = read_json(path) if path is not None else None
        if stored is not None:
            return stored
        document = compute()
        if path is not None:
            write_json(path, document)
        return document

    def get_or_compute_labels(
        self, compute: Callable[[], tuple[TensorDictBase, dict]]
    ) -> tuple[TensorDictBase, dict]:
        """The labels and their figures stored in ``labels.pt``, or ``compute()`` stored there."""
        path = self.path("labels.pt")
        stored = load_tensors(path) if path is not None else None
        if stored is not None:
            return TensorDict(stored["labels"], batch_size=[stored["count"]]), stored["stats"]
        labels, stats = compute()
        if path is not None:
            save_tensors(path, {"labels": labels.to_dict(), "count": labels.shape[0], "stats": stats})
        return labels, stats

    def clear(self) -> None:
        """Drop the artefacts (and the run key's directory once it is empty)."""
        if self.directory is None:
            return
        shutil.rmtree(self.directory, ignore_errors=True)
        try:
            self.directory.parent.rmdir()
        except OSError:
            pass  # other seeds of this config are still in progress, or it is already gone


def dynamics_store(cfg: DictConfig, demos: TensorDictBase, seed: int, cache: SeedCache) -> SeedCache:
    """Where ``seed``'s dynamics model is trained and kept: with ``shared_cache`` set, in that folder under a key of
    everything the dynamics stage reads (task, data, dynamics, the label type a bound selection ranks by, the
    budget's caps, the demonstrations), so runs that differ only in later stages train it once; else ``cache``."""
    if not cfg.shared_cache:
        return cache
    settings = {key: OmegaConf.to_container(cfg[key], resolve=True) for key in ("task", "data", "dynamics")}
    settings.update(demos=cfg.budget.demos, max_episode_steps=cfg.budget.max_episode_steps,
                    max_dynamics_steps=cfg.budget.max_dynamics_steps)
    if cfg.dynamics.selection.mode == "bound":  # the candidates are ranked by the bound of this label type
        settings["labels_mode"] = cfg.labels.mode
    return _shared_store(cfg, f"dynamics-{short_hash(settings)}-{fingerprint(demos)}", seed)


def expert_store(cfg: DictConfig, seed: int, cache: SeedCache) -> SeedCache:
    """Where ``seed``'s evaluation of the expert is kept: with ``shared_cache`` set, in that folder under a key of
    everything it reads (task, data, the evaluation's perturbation and seeds, the episodes and their length), so the
    candidates of a selection evaluate the expert once per seed; else ``cache``."""
    if not cfg.shared_cache:
        return cache
    settings = {key: OmegaConf.to_container(cfg[key], resolve=True) for key in ("task", "data", "eval")}
    settings.update(eval_episodes=cfg.budget.eval_episodes, max_episode_steps=cfg.budget.max_episode_steps)
    return _shared_store(cfg, f"expert-{short_hash(settings)}", seed)


def _shared_store(cfg: DictConfig, key: str, seed: int) -> SeedCache:
    return SeedCache(Path(cfg.shared_cache) / key / f"seed{seed}")


def holding(store: SeedCache, cache: SeedCache) -> ContextManager:
    """The lock of ``store`` while it is one runs share (not the seed's own ``cache``), so a second run waits and
    reuses what the first computed."""
    return file_lock(store.directory / "lock") if store is not cache else nullcontext()

