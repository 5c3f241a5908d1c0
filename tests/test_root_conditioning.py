"""The root_conditioning diagnostic: a barely varying input makes the raw Jacobian steep, and roots are counted."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch

from ccil_rl.diagnose.root_conditioning import root_conditioning
from ccil_rl.modules.dynamics import ResidualDynamics

from conftest import REPO_ROOT, make_transitions


def _model(data, eps: float) -> ResidualDynamics:
    torch.manual_seed(0)
    return ResidualDynamics(3, 1, hidden=(16, 16), obs_std_eps=eps).fit_normalization(data)


def test_a_barely_varying_dimension_is_the_steepest_column_and_the_input_floor_flattens_it():
    data = make_transitions(256, seed=0)
    data["observation"][:, 1] = 1e-5 * torch.tensor([1.0, -1.0]).repeat(128)
    plain, floored = (root_conditioning(_model(data, eps), data["observation"], data["action"], tolerance=1e-5,
                                        max_iterations=50) for eps in (0.0, 1e-3))
    columns = plain["jacobian_column_norm_median"]
    assert max(range(3), key=columns.__getitem__) == 1 and plain["input_std"][1] < 1e-4
    assert floored["jacobian_column_norm_median"][1] < columns[1] / 50
    assert plain["condition_median"] > floored["condition_median"] >= 1.0


def test_a_contracting_model_finds_every_root_at_its_residual_distance():
    data = make_transitions(128, seed=1)
    model = _model(data, 0.0)
    with torch.no_grad():
        model.net[-1].weight.zero_()
        model.net[-1].bias.fill_(0.0)  # f̂ = the mean residual: the root is s* − mean residual
    figures = root_conditioning(model, data["observation"], data["action"], tolerance=1e-5, max_iterations=50)
    assert figures["converged_fraction"] == 1.0
    assert figures["label_distance_median"] == pytest.approx(float(model.residual_norm.loc.norm()), rel=1e-4)
    assert figures["jacobian_norm_median"] == 0.0


def test_the_command_writes_one_record_per_saved_dynamics_seed(pendulum_smoke_run, tmp_path):
    out = tmp_path / "root_conditioning.json"
    proc = subprocess.run([sys.executable, "-m", "ccil_rl.diagnose", "root_conditioning", str(pendulum_smoke_run),
                           "--transitions", "64", "--out", str(out)], cwd=REPO_ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    record = json.loads(out.read_text())
    assert record["seeds"] == [0] and record["transitions"] == 64
    assert 0.0 <= record["per_seed"]["0"]["converged_fraction"] <= 1.0
    assert "roots found" in proc.stdout
