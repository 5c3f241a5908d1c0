"""After-the-fact diagnostics of runs and results: ``python -m ccil_rl.diagnose KIND ...``.

Each kind is one module of this package, named in :data:`KINDS`: the first line of its docstring is its summary,
``add_arguments(parser)`` declares its options and ``main(args)`` runs it. The modules are imported only when
used (:func:`kind_module`), so the report reads :mod:`ccil_rl.diagnose.records`, the kinds' record tables,
without importing the measurements.
"""
from __future__ import annotations

import importlib
from types import ModuleType

KINDS = ("label_settings", "label_reach", "label_geometry", "drift_onset", "policy_sensitivity", "input_scales",
         "episode_tails", "robustness", "slack_costs", "root_conditioning")


def kind_module(kind: str) -> ModuleType:
    """The module of ``kind``, one of :data:`KINDS`."""
    return importlib.import_module(f"{__name__}.{kind}")
