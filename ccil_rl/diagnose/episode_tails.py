"""Typical episodes and the bad tail: per-episode returns pooled over a run's seeds.

``python -m ccil_rl.diagnose episode_tails results/raw/drone_flythrough --below=-1e5``

Where the reward is unbounded below (the drones' negative squared tracking error), a seed's mean return is
decided by the few episodes that diverge. This prints, per method, the median return over all evaluation
episodes of the given raw result directories (``seed<N>.json``) and the share of episodes with a return below
``--below``, with the number of seeds that have any.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

from ccil_rl.methods import METHOD_NAMES


def tails(seed_records: list[dict], below: float) -> dict[str, dict]:
    """Per method: episodes, median episode return, share of episodes below ``below``, seeds with any."""
    out = {}
    for method in ("expert", *METHOD_NAMES):
        evaluations = [r.get("expert") if method == "expert" else r["methods"].get(method) for r in seed_records]
        per_seed = [e["returns"] for e in evaluations if e and e.get("returns")]
        if not per_seed:
            continue
        episodes = [x for returns in per_seed for x in returns]
        out[method] = {"episodes": len(episodes), "median": statistics.median(episodes),
                       "below_fraction": sum(x < below for x in episodes) / len(episodes),
                       "seeds_with_any": sum(any(x < below for x in returns) for returns in per_seed),
                       "seeds": len(per_seed)}
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``RAW_DIR...`` and ``--below``."""
    parser.add_argument("raw_dirs", type=Path, nargs="+", help="directories of seed<N>.json raw results")
    parser.add_argument("--below", type=float, required=True, help="return under which an episode counts as the tail")


def main(args: argparse.Namespace) -> None:
    """Print a row per raw result directory and method; a directory without seed files is a one-line error."""
    records = {}
    for raw in args.raw_dirs:
        files = sorted(raw.glob("seed*.json"))
        if not files:
            sys.exit(f"error: no seed<N>.json in {raw}")
        records[raw] = [json.loads(f.read_text()) for f in files]
    print(f"| results | method | episodes | median episode return | episodes below {args.below:g} | seeds with any |")
    print("|---|---|---|---|---|---|")
    for raw, seed_records in records.items():
        for method, t in tails(seed_records, args.below).items():
            print(f"| {raw} | {method} | {t['episodes']} | {t['median']:.4g} | {100 * t['below_fraction']:.1f}% | "
                  f"{t['seeds_with_any']}/{t['seeds']} |")
