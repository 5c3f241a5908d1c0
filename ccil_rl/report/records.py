"""The benchmark outputs (``results/benchmarks/<name>.json``) as a table; the diagnostics' record tables are in
:mod:`ccil_rl.diagnose.records`."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from ccil_rl.report.load import load_records
from ccil_rl.report.markdown import Column, render

Record = dict[str, Any]  # one benchmark's JSON output: ``benchmark``, ``machine`` and its ``cases``


def _machine(bench: Record) -> str:
    m = bench["machine"]
    return f"{m['cpu']}, {m['cores']} cores, {m['threads']} torch thread(s), torch {m['torch']}"


BENCHMARK_COLUMNS: list[Column[tuple[Record, Record]]] = [
    Column("benchmark", lambda item: item[0]["benchmark"]),
    Column("case", lambda item: item[1]["name"]),
    Column("ours", lambda item: f"{item[1]['ours']:.4g} {item[1]['unit']}"),
    Column("reference", lambda item: f"{item[1]['reference']:.4g} {item[1]['unit']}"),
    Column("ratio", lambda item: f"{item[1]['ratio']:.3g}× "
                                 f"({'higher is better' if item[1].get('higher_is_better') else 'lower is better'})"),
]


def performance_markdown(directory: Path) -> str | None:
    """A table of the committed benchmark outputs (``results/benchmarks/<name>.json``); None without any."""
    benches = load_records(directory)
    if not benches:
        return None
    lines = render(BENCHMARK_COLUMNS, [(bench, case) for bench in benches for case in bench["cases"]])
    machines = "; ".join(sorted({_machine(bench) for bench in benches}))
    lines += ["", f"Machine: {machines}. Reproduce with `python benchmarks/<name>.py > results/benchmarks/<name>.json`."]
    return "\n".join(lines)
