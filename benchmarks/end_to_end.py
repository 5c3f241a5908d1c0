"""Wall time of one seed per pipeline stage, before and after a change, from the two runs' results.json.

Both runs are one development seed of the same config (e.g. ``task=hopper data=d4rl_paper budget=paper_capped
'seeds=[0]' robustness.enabled=true threads=1``; a held-out seed would need the task's selection record,
docs/protocol.md), started at the same time on the same machine, one from the code before the change and one from
the code after it; the timings are the ones the pipeline writes into ``results.json``. ``ratio`` is after ÷ before
(lower is better). The evaluation returns and the robustness sweep must be identical; the label certificates'
within-bound fraction may differ by sampling (``budget.max_certificate_labels``), and ``certificate_difference``
records by how much beside the standard error of the sample.

``python benchmarks/end_to_end.py BEFORE/results.json AFTER/results.json``
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import case, emit  # noqa: E402

STAGES = ("dynamics", "labels", "policies", "evaluation", "robustness", "total")


def certificate_difference(before: dict, after: dict) -> dict | None:
    """After − before of the seeds' certificate within-bound fractions, with the sample's standard error."""
    fractions = [[r.get("certificate", {}).get("within_bound_fraction") for r in run["labels"].get("per_seed", [])]
                 for run in (before, after)]
    pairs = [(b, a) for b, a in zip(*fractions) if a is not None and b is not None]
    if not pairs:
        return None
    checked = [r["certificate"]["labels"] for r in after["labels"]["per_seed"] if r.get("certificate")]
    return {"difference": [a - b for b, a in pairs], "labels_checked": checked,
            "standard_error_bound": [0.5 / n ** 0.5 for n in checked]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args()
    before, after = (json.loads(p.read_text()) for p in (args.before, args.after))
    same = all(before["methods"][m]["per_seed"] == after["methods"][m]["per_seed"] for m in before["methods"])
    sweeps = [(run.get("robustness") or {}).get("perturbation") for run in (before, after)]
    # the task by name: a later version's task config may hold fields the earlier one did not know
    if before["task"] != after["task"] or before["seeds"] != after["seeds"]:
        sys.exit("error: the two runs are not of the same task and seeds")
    cases = [case(f"{before['task']}_{stage}", after["timings_s"][stage], before["timings_s"][stage], "s/seed",
                  higher_is_better=False) for stage in STAGES if stage in before["timings_s"]]
    emit("end_to_end", cases, seeds=after["seeds"], budget=after["budget"], identical_returns=same,
         identical_robustness_sweep=sweeps[0] == sweeps[1] if sweeps[0] is not None else None,
         certificate_difference=certificate_difference(before, after), run_environment=after["environment"],
         runs={"before": str(args.before), "after": str(args.after)})


if __name__ == "__main__":
    main()
