"""The development-seed choices behind the published rows: one line per axis of every selection record
(``results/selection/<task>.json``, :mod:`ccil_rl.protocol.select`), each candidate's mean development return
(and success rate, where the task has one and the record holds it) with the winner in bold, so a reader sees what
was tried and by how much the winner won.
"""
from __future__ import annotations

import json
from pathlib import Path

from ccil_rl.report.markdown import Column, render


def candidate_cell(candidate: dict, winner: bool) -> str:
    """``option: mean`` and, where the record has it, the success rate (bold for the winner); the reason for an
    option this machine could not hold."""
    option = " ".join(candidate["option"]) or "(as configured)"
    if candidate.get("does_not_fit"):
        return f"{option}: does not fit in memory"
    success = candidate.get("success_rate")
    text = f"{option}: {candidate['mean']:.4g}" + ("" if success is None else f" ({100 * success:.0f}% success)")
    return f"**{text}**" if winner else text


COLUMNS = [
    Column("task", lambda row: row[0]),
    Column("axis (judged by)", lambda row: f"{row[1]['axis']} ({row[1]['judge']})"),
    Column("candidates: mean development return", lambda row: "; ".join(
        candidate_cell(c, i == row[1]["winner"]) for i, c in enumerate(row[1]["candidates"]))),
]


def choices_table(directory: Path) -> list[str]:
    """The table over ``directory/selection/*.json`` records that hold a protocol selection; [] when none does."""
    records = {path.stem: json.loads(path.read_text()).get("protocol")
               for path in sorted((directory / "selection").glob("*.json"))}
    records = {name: record for name, record in records.items() if record is not None}
    rows = [(name, axis) for name, record in records.items() for axis in record["axes"]]
    if not rows:
        return []
    seeds = sorted({tuple(record["development_seeds"]) for record in records.values()})
    note = ("Development seeds " + " / ".join(", ".join(map(str, s)) for s in seeds) +
            ", evaluation episodes offset away from every evaluation seed (docs/protocol.md); bold: the winner.")
    return [*render(COLUMNS, rows), "", note]
