"""The config contract's parts: a field declared with its doc, range rule and whether it affects results.

:func:`setting` and :func:`group` declare a schema field (a ``dataclasses.field`` whose metadata holds the
contract; OmegaConf and Hydra ignore metadata, so the schema composes as before). :func:`walk` lists every field
of a schema with its dotted path; validation (:func:`ccil_rl.config.validate_config`), the config hash
(:func:`ccil_rl.run.cache.config_hash`) and ``docs/config.md`` (:mod:`ccil_rl.config_docs`) read it.
"""
from __future__ import annotations

import copy
import dataclasses
import functools
import typing
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

#: metadata ``earlier`` of a field that existed when the first runs were cached
CURRENT = object()


@dataclass(frozen=True)
class Rule:
    """A range or choice check: ``holds(value)``, the phrase ``wants`` an error says was expected, and a value
    it rejects (``example_bad``, for tests)."""

    wants: str
    test: Callable[[Any], bool]
    bad: Any

    def holds(self, value: Any) -> bool:
        return bool(self.test(value))

    def example_bad(self) -> Any:
        return self.bad


def positive(wants: str = "a positive number") -> Rule:
    """A number above 0."""
    return Rule(wants, lambda v: v > 0, 0)


def non_negative(wants: str = "a non-negative number") -> Rule:
    """A number of at least 0."""
    return Rule(wants, lambda v: v >= 0, -1)


def at_least(low: int, wants: str | None = None) -> Rule:
    """An integer of at least ``low``."""
    return Rule(wants or f"an integer of at least {low}", lambda v: v >= low, low - 1)


def one_of(choices: Sequence[str], wants: str | None = None) -> Rule:
    """One of ``choices``."""
    choices = tuple(choices)
    return Rule(wants or f"one of {choices}", lambda v: v in choices, "not-a-choice")


def interval(low: float, high: float, *, open_low: bool = False, open_high: bool = False) -> Rule:
    """A number in ``[low, high]``, either end open."""
    wants = f"a value in {'(' if open_low else '['}{low}, {high}{')' if open_high else ']'}"
    above = (lambda v: v > low) if open_low else (lambda v: v >= low)
    below = (lambda v: v < high) if open_high else (lambda v: v <= high)
    return Rule(wants, lambda v: above(v) and below(v), high if open_high else high + 1)


def optional(rule: Rule, wants: str | None = None) -> Rule:
    """``rule`` or None (``null`` in YAML)."""
    return Rule(wants or f"{rule.wants} or null", lambda v: v is None or rule.holds(v), rule.bad)


def non_empty_list(item: Callable[[Any], bool], wants: str, bad_item: Any) -> Rule:
    """A non-empty list whose every item passes ``item``."""
    return Rule(wants, lambda v: len(v) > 0 and all(item(x) for x in v), [bad_item])


def setting(default: Any, doc: str, rule: Rule | None = None, *, affects_results: bool = True,
            earlier: Any = CURRENT) -> Any:
    """A schema field with its contract (a list or dict default is copied per instance).

    ``affects_results=False`` leaves the field out of the config hash. ``earlier`` marks a field added after
    runs were cached, with the value that reproduces the behaviour from before it existed: the hash leaves the
    field out at that value, so those runs stay valid.
    """
    metadata = {"doc": doc, "rule": rule, "affects_results": affects_results, "earlier": earlier}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=functools.partial(copy.deepcopy, default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def group(schema: type, doc: str, *, affects_results: bool = True) -> Any:
    """A field holding a nested schema (a config group), with its doc."""
    metadata = {"doc": doc, "rule": None, "affects_results": affects_results, "earlier": CURRENT}
    return dataclasses.field(default_factory=schema, metadata=metadata)


@dataclass(frozen=True)
class Entry:
    """One field of a schema as the contract sees it."""

    path: str  # dotted, e.g. "policy.lr"
    hint: Any  # the field's type
    default: Any
    doc: str
    rule: Rule | None
    affects_results: bool  # False when it or a group above it does not
    earlier: Any  # CURRENT, or the value a field added later had before it existed

    @property
    def is_group(self) -> bool:
        return isinstance(self.hint, type) and dataclasses.is_dataclass(self.hint)


def walk(schema: type, prefix: str = "", affects_results: bool = True) -> Iterator[Entry]:
    """Every field of ``schema``, depth first in declaration order, a group before its fields."""
    hints = typing.get_type_hints(schema)
    for f in dataclasses.fields(schema):
        meta = f.metadata
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        entry = Entry(f"{prefix}{f.name}", hints[f.name], default, meta.get("doc", ""), meta.get("rule"),
                      affects_results and meta.get("affects_results", True), meta.get("earlier", CURRENT))
        yield entry
        if entry.is_group:
            yield from walk(entry.hint, f"{entry.path}.", entry.affects_results)
