"""The command line the run-measuring kinds of ``python -m ccil_rl.diagnose`` (:mod:`ccil_rl.diagnose`) share:
measure a finished run directory (``RUN_DIR``) or print earlier records (``--show FILE...``), merge the record into
``--out`` per seed, and report what a run directory lacks, or a record that does not merge, as a one-line error."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable, Sequence

from ccil_rl.artifacts import merge_seed_record, read_json
from ccil_rl.errors import SavedRunError


def add_measurement_arguments(parser: argparse.ArgumentParser, *, show: bool = True) -> None:
    """Add ``RUN_DIR``, ``--out`` and, with ``show``, ``--show FILE...`` (then ``RUN_DIR`` is optional)."""
    parser.add_argument("run_dir", type=Path, nargs="?" if show else None, help="a finished run directory to measure")
    if show:
        parser.add_argument("--show", type=Path, nargs="+", default=None, metavar="FILE",
                            help="print the tables of earlier records instead of measuring")
    parser.add_argument("--out", type=Path, default=None,
                        help="JSON file for the per-seed figures; an existing one keeps its other seeds")


def run_measurement(args: argparse.Namespace, measure: Callable[[argparse.Namespace], dict],
                    report: Callable[[dict], None], same: Sequence[str]) -> dict | None:
    """``report`` each ``--show`` record, or ``measure`` the run directory, merge the record into ``--out`` (its
    ``same`` keys must match an existing file's) and ``report`` it; the record, None after ``--show``. Exits with
    a one-line error for bad arguments, a run directory that lacks what ``measure`` needs, or a record that does
    not merge."""
    shown = getattr(args, "show", None)
    if (args.run_dir is None) == (shown is None):
        sys.exit("error: give either RUN_DIR or --show FILE...")
    if shown:
        for path in shown:
            record = read_json(path)
            if record is None:
                sys.exit(f"error: {path} is missing or not JSON")
            report(record)
        return None
    try:
        record = measure(args)
    except SavedRunError as err:
        sys.exit(f"error: {err}")
    if args.out:
        try:
            record = merge_seed_record(args.out, record, same=same)
        except ValueError as err:
            sys.exit(f"error: {err}")
    report(record)
    return record
