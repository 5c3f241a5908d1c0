"""Add each point's labels to a curve file written before its points kept them, from its runs' per-seed records.

``python scripts/curve_labels.py results/curves/hopper.json SEEDS_DIR``

``SEEDS_DIR`` holds ``demos<n>/seeds/seed<k>.json`` for every point and seed, as ``results/curves/in-progress/<task>/``
did while the curve ran (``git archive <commit> results/curves/in-progress/<task> | tar -x -C DIR``). A record is
used only if its every method's return is the curve's for that point and seed, so the labels belong to the very
runs the curve scores; the labels are aggregated as a run aggregates them (``aggregate_labels``).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ccil_rl.artifacts import write_json
from ccil_rl.curve_schema import Curve, CurvePoint
from ccil_rl.run.aggregate import aggregate_labels


def point_records(point: CurvePoint, seeds_dir: Path) -> list[dict]:
    """The per-seed records of ``point``, checked against its returns; exits with one line where one is missing or
    differs."""
    records = []
    for row in point["methods"][next(iter(point["methods"]))]["per_seed"]:
        path = seeds_dir / f"demos{point['demos']}" / "seeds" / f"seed{row['seed']}.json"
        if not path.exists():
            sys.exit(f"error: {path} is missing")
        record = json.loads(path.read_text())
        for method, rows in point["methods"].items():
            curve_return = next(r["return_mean"] for r in rows["per_seed"] if r["seed"] == row["seed"])
            if record["methods"][method]["return_mean"] != curve_return:
                sys.exit(f"error: {path}: {method}'s return {record['methods'][method]['return_mean']} is not the "
                         f"curve's {curve_return}")
        records.append(record)
    return records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("curve", type=Path)
    parser.add_argument("seeds_dir", type=Path)
    args = parser.parse_args()
    curve: Curve = json.loads(args.curve.read_text())
    for point in curve["points"]:
        point["labels"] = aggregate_labels(point_records(point, args.seeds_dir))
    write_json(args.curve, curve)
    print(f"{args.curve}: labels added to {len(curve['points'])} points")


if __name__ == "__main__":
    main()
