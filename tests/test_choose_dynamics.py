"""scripts/choose_dynamics.py ranks the D.3 sweep on a development split and records the chosen model."""
from __future__ import annotations

import json
import subprocess
import sys

from conftest import REPO_ROOT


def test_choose_dynamics_records_every_candidate_and_the_smallest_bound(tmp_path):
    out = tmp_path / "choice.json"
    subprocess.run(
        [sys.executable, str(REPO_ROOT / "scripts" / "choose_dynamics.py"), "pendulum_cont", "budget=smoke",
         "dynamics.selection.lipschitz=[2.0,5.0]", "dynamics.selection.penalty_weight=[0.5]",
         "dynamics.selection.sampling_sigma=[1e-4]", "--max-steps", "3", "--cache", str(tmp_path / "cache"),
         "--out", str(out)],
        check=True, cwd=tmp_path, capture_output=True, text=True,
    )
    record = json.loads(out.read_text())
    candidates = record["selection"]["candidates"]
    assert record["development_seed"] == 0 and len(candidates) == 3
    assert all(c["figures"]["optim_steps"] == 3 for c in candidates)
    best = min(candidates, key=lambda c: c["bound"])
    assert best["chosen"] and record["chosen"]["continuity"] == best["continuity"]
    assert record["chosen"].get("lipschitz") == best.get("lipschitz")
