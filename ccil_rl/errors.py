"""User-facing errors: raised for bad input or a failed stage, reported as one line by the command line."""
from __future__ import annotations

from typing import Any


class CCILError(Exception):
    """An error the user can act on; the message names the field or stage and what was expected."""


class ConfigError(CCILError):
    """An invalid configuration value."""


class DataError(CCILError):
    """Invalid or unreadable demonstrations."""


class DoesNotFitError(DataError):
    """Data a run would need that this machine's memory cannot hold, found before the stage that makes them."""


class TrainingError(CCILError):
    """A training stage that cannot go on (e.g. a non-finite loss)."""


class SavedRunError(CCILError):
    """A finished run directory that lacks, or contradicts, what a measurement on its saved files needs."""


def check(condition: bool, field: str, expected: str, value: Any) -> None:
    """A one-line :class:`ConfigError` ``<field>: expected <expected>, got <value>`` unless ``condition``."""
    if not condition:
        raise ConfigError(f"{field}: expected {expected}, got {value!r}")
