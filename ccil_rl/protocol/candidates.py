"""The declared candidate set of a task: axes chosen one after another, each judged by one method."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ccil_rl.errors import check
from ccil_rl.methods import METHOD_NAMES


@dataclass(frozen=True)
class Axis:
    """One choice: ``options`` (each a tuple of Hydra overrides; an empty one keeps the config as it is),
    judged by the mean development return of method ``judge``."""

    name: str
    judge: str
    options: tuple[tuple[str, ...], ...]


def axes_from_config(candidates: Any) -> list[Axis]:
    """The axes of ``protocol.candidates`` (a list of ``{name, judge, options}``), checked."""
    axes = []
    for i, node in enumerate(candidates):
        where = f"protocol.candidates[{i}]"
        check(isinstance(node.get("name"), str) and bool(node.get("name")), f"{where}.name", "a non-empty name",
              node.get("name"))
        check(node.get("judge") in METHOD_NAMES, f"{where}.judge", f"one of {METHOD_NAMES}", node.get("judge"))
        options = node.get("options") or []
        check(len(options) > 0 and all(hasattr(o, "__iter__") and not isinstance(o, str) for o in options),
              f"{where}.options", "a non-empty list of override lists", options)
        axes.append(Axis(node["name"], node["judge"], tuple(tuple(str(x) for x in option) for option in options)))
    names = [a.name for a in axes]
    check(len(set(names)) == len(names), "protocol.candidates", "axes with distinct names", names)
    return axes
