"""scripts/noise_response.py: a finished run's saved policies under the release's perturbation at several sizes."""
from __future__ import annotations

import json
import subprocess
import sys

from conftest import REPO_ROOT


def test_at_the_runs_own_perturbation_the_returns_and_success_rates_are_the_runs_own_evaluation(pendulum_smoke_run, tmp_path):
    out = tmp_path / "noise.json"
    proc = subprocess.run([sys.executable, "scripts/noise_response.py", str(pendulum_smoke_run), "--levels", "0", "0.5",
                           "--episodes", "2", "--out", str(out)], cwd=REPO_ROOT, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    figures = json.loads(out.read_text())
    recorded = json.loads((pendulum_smoke_run / "results.json").read_text())
    assert figures["run_sigma"] == [0.0, 0.0] and set(figures["methods"]) == set(recorded["methods"])
    for method, row in figures["methods"].items():
        own = [seed["return_mean"] for seed in recorded["methods"][method]["per_seed"]]
        assert [levels[0] for levels in row["per_seed"].values()] == own  # σ = 0: the run's own episodes
        assert all(levels[1] != levels[0] for levels in row["per_seed"].values())  # σ = 0.5 perturbs them
        own_success = [seed["success_rate"] for seed in recorded["methods"][method]["per_seed"]]
        assert [levels[0] for levels in row["success_per_seed"].values()] == own_success
