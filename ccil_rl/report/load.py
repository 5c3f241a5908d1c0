"""Reading the committed JSON: results files, random-policy references, and measurement records."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ccil_rl.schema import Results


def _json_files(directory: Path) -> list[Path]:
    return sorted(directory.glob("*.json"))


def load_results(directory: Path) -> dict[str, Results]:
    """``{file stem: results}`` for the top-level ``*.json`` of ``directory``."""
    return {p.stem: json.loads(p.read_text()) for p in _json_files(directory)}


def load_records(directory: Path) -> list[dict[str, Any]]:
    """Every ``*.json`` record of ``directory``, by file name ([] when it does not exist)."""
    return [json.loads(p.read_text()) for p in _json_files(directory)]


def load_reference(directory: Path, name: str) -> dict[str, Any] | None:
    """The random-policy reference of ``name``; None when absent or still missing seeds (``--seeds`` runs)."""
    path = directory / "references" / f"{name}.json"
    reference = json.loads(path.read_text()) if path.exists() else None
    return None if reference is None or reference.get("seeds_missing") else reference
