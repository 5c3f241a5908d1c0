"""scripts/matched_steps.py: BC and CCIL as configured, then BC trained for CCIL's optimiser steps."""
from __future__ import annotations

import json
import subprocess
import sys

from conftest import REPO_ROOT

CHEAP = ["budget=smoke", "budget.max_policy_steps=null", "budget.eval_episodes=2", "protocol.development_seeds=[0]",
         "progress=false", "logger.backend=none"]


def test_the_matched_bc_takes_cclis_optimiser_steps_and_the_configured_bc_its_own(tmp_path):
    out = tmp_path / "matched.json"
    proc = subprocess.run([sys.executable, "scripts/matched_steps.py", "pendulum_cont", "--demos", "1",
                           "--runs", str(tmp_path / "runs"), "--out", str(out), "--extra", *CHEAP],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    bc, ccil, matched = json.loads(out.read_text())["rows"]
    assert (bc["method"], ccil["method"], matched["method"]) == ("bc", "ccil", "bc")
    # pendulum_cont's 20 DisturbedAction draws a transition: CCIL trains on 21 times BC's data for the same epochs
    assert matched["epochs_factor"] == 21 and matched["epochs"] == 21 * bc["epochs"] == 21 * ccil["epochs"]
    assert ccil["optim_steps"][0] > 20 * bc["optim_steps"][0]
    assert abs(matched["optim_steps"][0] - ccil["optim_steps"][0]) <= 1
    assert matched["seeds"] == bc["seeds"] == [0] and matched["returns"] != bc["returns"]
