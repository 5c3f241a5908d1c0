"""The task registry: every domain module's tasks under one name space.

A domain module (``ccil_rl.domains.<domain>``) exposes ``TASKS: dict[str, TaskSpec]``; building a spec must
be cheap, so simulators with slow imports (MuJoCo, MetaWorld) import them inside ``make_env``. The generic
``task=gym`` is not registered here: its spec is read off the env the config names (:mod:`ccil_rl.run.task`).
"""
from __future__ import annotations

import importlib

from ccil_rl.errors import ConfigError
from ccil_rl.task_spec import TaskSpec

_DOMAIN_MODULES = (
    "ccil_rl.domains.pendulum",
    "ccil_rl.domains.drone",
    "ccil_rl.domains.mujoco",
    "ccil_rl.domains.metaworld",
    "ccil_rl.domains.f1tenth",
)


def _collect() -> dict[str, TaskSpec]:
    tasks: dict[str, TaskSpec] = {}
    for module_name in _DOMAIN_MODULES:
        for name, spec in importlib.import_module(module_name).TASKS.items():
            if name in tasks:
                raise RuntimeError(f"task '{name}' is registered by two domains")
            tasks[name] = spec
    return tasks


TASKS: dict[str, TaskSpec] = _collect()


def get_task(name: str) -> TaskSpec:
    """The spec of ``name``; a :class:`ConfigError` listing the known tasks otherwise."""
    if name not in TASKS:
        raise ConfigError(f"task.name: unknown task '{name}'; known tasks: {', '.join(sorted(TASKS))}; and gym, for "
                          "any gymnasium env (task.env_id)")
    return TASKS[name]


__all__ = ["TASKS", "TaskSpec", "get_task"]
