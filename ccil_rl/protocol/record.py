"""A task's selection record (``results/selection/<task>[-<data>].json``, key ``protocol``) and the settings it
fixes: every config field that changes results, apart from those that say what is measured.

``dynamics.continuity`` is compared as its option reads it (:func:`~ccil_rl.objectives.continuity.continuity_node`
of :func:`~ccil_rl.objectives.continuity.make_continuity`): a task's YAML may carry settings of other options,
which the run drops before the guard sees it, while a selection records the settings as composed."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from ccil_rl.artifacts import read_json

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_RECORDS = ROOT / "results" / "selection"

# what a run measures rather than what it trains: free to differ between the selection and the held-out run
MEASUREMENT_FIELDS = ("seeds", "budget.seeds", "budget.eval_episodes", "budget.validation_episodes",
                      "budget.max_certificate_labels", "budget.max_label_error_transitions",
                      "eval.seed_offset", "robustness", "protocol")


def record_path(cfg: DictConfig) -> Path:
    """Where the record of ``cfg``'s task and data source lives (``protocol.records`` or results/selection)."""
    folder = Path(cfg.protocol.records) if cfg.protocol.records else DEFAULT_RECORDS
    source = cfg.data.source
    return folder / (f"{cfg.task.name}.json" if source == "expert" else f"{cfg.task.name}-{source}.json")


def load_record(cfg: DictConfig) -> dict | None:
    """The ``protocol`` part of the task's record, or None when the task has none."""
    document = read_json(record_path(cfg))
    return None if document is None else document.get("protocol")


def _flatten(value: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten(item, f"{prefix}.{key}" if prefix else str(key), out)
    else:
        out[prefix] = value


_ABSENT = object()


def result_settings(cfg: DictConfig, skip_absent: bool = False) -> dict[str, Any]:
    """The fields of ``cfg`` that change results, flattened to dotted paths, without the measurement fields
    (``skip_absent``: leave out the fields ``cfg`` does not have, as a config saved before they existed)."""
    from ccil_rl.config import Config
    from ccil_rl.config_fields import walk

    flat: dict[str, Any] = {}
    for entry in walk(Config):
        if entry.is_group or not entry.affects_results or _measured(entry.path):
            continue
        value = OmegaConf.select(cfg, entry.path, default=_ABSENT)
        if value is _ABSENT:
            if skip_absent:
                continue
            value = None
        _flatten(OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value, entry.path, flat)
    return _as_option_reads_it(flat)


def recorded_settings(record: dict) -> dict[str, Any]:
    """The settings a record fixes, completed with the fields added since it was written, each at the value that
    reproduces the behaviour from before it existed (its ``earlier``), as the config hash treats them."""
    from ccil_rl.config import Config
    from ccil_rl.config_fields import CURRENT, walk

    settings = dict(record["settings"])
    for entry in walk(Config):
        if entry.is_group or not entry.affects_results or _measured(entry.path) or entry.earlier is CURRENT:
            continue
        if entry.path not in settings and not any(k.startswith(entry.path + ".") for k in settings):
            _flatten(entry.earlier, entry.path, settings)
    return _as_option_reads_it(settings)


CONTINUITY_PATH = "dynamics.continuity"


def _as_option_reads_it(flat: dict[str, Any]) -> dict[str, Any]:
    """``flat`` with its ``dynamics.continuity`` fields replaced by those of the option they build; left as they are
    where they build none (a config recorded before options were nodes)."""
    from ccil_rl.errors import ConfigError
    from ccil_rl.objectives.continuity import continuity_node, make_continuity

    prefix = CONTINUITY_PATH + "."
    node: dict[str, Any] = {}
    for key, value in flat.items():
        if key.startswith(prefix):
            *parents, leaf = key[len(prefix):].split(".")
            parent = node
            for name in parents:
                parent = parent.setdefault(name, {})
            parent[leaf] = value
    try:
        normalised: dict[str, Any] = {}
        _flatten(continuity_node(make_continuity(node, CONTINUITY_PATH)), CONTINUITY_PATH, normalised)
    except ConfigError:
        return flat
    return {**{k: v for k, v in flat.items() if not k.startswith(prefix)}, **normalised}


def same_development_run(saved: dict, cfg: DictConfig, judge: str) -> bool:
    """Whether ``saved`` (a finished run's ``results.json``) is the run ``cfg`` asks for: the same settings (fields
    added since it ran at their ``earlier`` value), seeds, evaluation episodes and seed offset, with ``judge``
    trained."""
    config = OmegaConf.create(saved["config"])
    measured = ("seeds", "budget.eval_episodes", "eval.seed_offset")
    return (judge in saved.get("methods", {})
            and all(OmegaConf.select(config, f, default=_ABSENT) == OmegaConf.select(cfg, f) for f in measured)
            and recorded_settings({"settings": result_settings(config, skip_absent=True)}) == result_settings(cfg))


def _measured(path: str) -> bool:
    return any(path == f or path.startswith(f + ".") for f in MEASUREMENT_FIELDS)
