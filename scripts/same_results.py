"""Whether two ``results.json`` files hold the same results: every entry, the resolved config included, equal
apart from timings and the machine. ``python scripts/same_results.py BEFORE.json AFTER.json``; exit status 1
and the differing paths when they differ. Used to show that a refactor changed no figure."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

IGNORED = ("timings_s", "stage_parts_s", "environment")


def differences(before, after, path: str = "") -> list[str]:
    """The paths at which two JSON documents differ (``IGNORED`` keys left out at every level)."""
    if isinstance(before, dict) and isinstance(after, dict):
        keys = (set(before) | set(after)) - set(IGNORED)
        return [d for k in sorted(keys) for d in differences(before.get(k), after.get(k), f"{path}/{k}")]
    if isinstance(before, list) and isinstance(after, list) and len(before) == len(after):
        return [d for i, (b, a) in enumerate(zip(before, after)) for d in differences(b, a, f"{path}[{i}]")]
    return [] if before == after else [f"{path}: {before!r} != {after!r}"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    found = differences(json.loads(args.before.read_text()), json.loads(args.after.read_text()))
    for line in found:
        print(line)
    print(f"{args.before} and {args.after}: {'the same results' if not found else f'{len(found)} differences'}")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
