"""Markdown tables from declared columns: every table of the report is a list of :class:`Column` and rows."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Generic, Iterable, Sequence, TypeVar

Row = TypeVar("Row")


@dataclass(frozen=True)
class Column(Generic[Row]):
    """A table column: its header and how one row becomes its cell."""

    header: str
    cell: Callable[[Row], str]


def render(columns: Sequence[Column[Row]], rows: Iterable[Row], *, header: bool = True) -> list[str]:
    """The table's lines: header and separator, then one line per row (``header=False``: the row lines alone,
    to continue a table printed before)."""
    def line(cells: Iterable[str]) -> str:
        return "| " + " | ".join(cells) + " |"

    head = [line(c.header for c in columns), "|" + "---|" * len(columns)] if header else []
    return head + [line(c.cell(row) for c in columns) for row in rows]
