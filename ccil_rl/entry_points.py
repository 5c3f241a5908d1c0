"""``package.module:function`` strings from the config, imported with a one-line error naming the field."""
from __future__ import annotations

import importlib
from typing import Any, Callable

from ccil_rl.errors import ConfigError


def one_line(err: BaseException) -> str:
    """``Type: first line of the message``, for errors that must fit on one line."""
    text = str(err).strip()
    return f"{type(err).__name__}: {text.splitlines()[0]}" if text else type(err).__name__


def load_entry_point(spec: str, field: str) -> Callable[..., Any]:
    """The callable ``spec`` names (``package.module:attribute``, the attribute may be dotted); ``field`` is the
    config field it came from, named by every error."""
    module_name, sep, attribute = spec.partition(":")
    if not sep or not module_name or not attribute:
        raise ConfigError(f"{field}: expected 'package.module:function', got {spec!r}")
    try:
        target: Any = importlib.import_module(module_name)
    except Exception as err:  # a missing module, or one that fails while importing
        raise ConfigError(f"{field}: cannot import '{module_name}' ({one_line(err)})") from None
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise ConfigError(f"{field}: '{module_name}' has no attribute '{attribute}'")
        target = getattr(target, part)
    if not callable(target):
        raise ConfigError(f"{field}: '{spec}' is a {type(target).__name__}, not a callable")
    return target

