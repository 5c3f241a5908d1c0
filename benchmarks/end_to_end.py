"""Wall time of one seed of ``budget=paper`` per pipeline stage, before and after a change, from two results.json.

Both runs are one development seed of the same config (``task=pendulum_cont budget=paper 'seeds=[0]' threads=1``;
a held-out seed would need the task's selection record, docs/protocol.md), started
at the same time on the same machine, one from the code before the change and one from the code after it; the
timings are the ones the pipeline writes into ``results.json``. ``ratio`` is after ÷ before (lower is better), and
the results must be identical apart from timings.

``python benchmarks/end_to_end.py BEFORE/results.json AFTER/results.json``
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import case, emit  # noqa: E402

STAGES = ("dynamics", "labels", "policies", "evaluation", "total")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args()
    before, after = (json.loads(p.read_text()) for p in (args.before, args.after))
    same = all(before["methods"][m]["per_seed"] == after["methods"][m]["per_seed"] for m in before["methods"])
    if before["config"]["task"] != after["config"]["task"] or before["seeds"] != after["seeds"]:
        sys.exit("error: the two runs are not of the same task and seeds")
    cases = [case(f"{before['task']}_{stage}", after["timings_s"][stage], before["timings_s"][stage], "s/seed",
                  higher_is_better=False) for stage in STAGES]
    emit("end_to_end", cases, seeds=after["seeds"], budget=after["budget"], identical_returns=same,
         run_environment=after["environment"],
         runs={"before": str(args.before), "after": str(args.after)})


if __name__ == "__main__":
    main()
