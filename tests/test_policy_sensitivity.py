"""python -m ccil_rl.diagnose policy_sensitivity: exact figures on a linear policy, and a run directory end to end."""
from __future__ import annotations

import json
import subprocess
import sys

import torch
from torch import nn

from ccil_rl.diagnose import policy_sensitivity
from conftest import REPO_ROOT

COMMAND = [sys.executable, "-m", "ccil_rl.diagnose", "policy_sensitivity"]


def test_linear_policy_has_its_matrix_norm_and_the_perturbation_change():
    net = nn.Linear(3, 2, bias=False).requires_grad_(False)
    net.weight.copy_(torch.tensor([[3.0, 0.0, 0.0], [0.0, 1.0, 1.0]]))
    states = torch.randn(64, 3, generator=torch.Generator().manual_seed(1))
    wide = torch.full((2,), 1e6)
    figures = policy_sensitivity.sensitivity(net, states, [0.1, 0.5], -wide, wide, torch.Generator().manual_seed(2))
    assert abs(figures["jacobian_norm_mean"] - 3.0) < 1e-5  # ‖W‖₂ at every state
    noise = torch.Generator().manual_seed(2)
    for sigma in (0.1, 0.5):  # the sweep's perturbation (1 − σ)·s + σ·ξ, drawn in the same order
        perturbed = (1 - sigma) * states + sigma * torch.randn(states.shape, generator=noise)
        expected = ((perturbed - states) @ net.weight.T).norm(dim=-1).mean()
        assert abs(figures[f"action_change_mean@{sigma:g}"] - float(expected)) < 1e-5
    narrow = torch.full((2,), 0.01)  # the executed (clipped) action cannot move further than the box allows
    clipped = policy_sensitivity.sensitivity(net, states, [0.5], -narrow, narrow, torch.Generator().manual_seed(2))
    assert clipped["action_change_mean@0.5"] <= 0.02 * 2 ** 0.5 + 1e-7
    assert "expert_action_error_mean" not in figures  # measured only where the expert's actions are given


def test_expert_action_error_is_the_executed_actions_mean_distance_from_the_experts():
    net = nn.Linear(2, 2, bias=False).requires_grad_(False)
    net.weight.copy_(torch.eye(2))
    states = torch.tensor([[0.5, 0.0], [2.0, 0.0]])
    expert = torch.tensor([[0.5, 0.3], [0.0, 0.0]])
    box = torch.ones(2)  # the second state's action (2, 0) is executed as (1, 0)
    figures = policy_sensitivity.sensitivity(net, states, [], -box, box, torch.Generator().manual_seed(0), expert)
    assert abs(figures["expert_action_error_mean"] - (0.3 + 1.0) / 2) < 1e-6


def test_a_run_directory_gives_figures_for_every_method_and_seed(tmp_path, pendulum_smoke_run):
    run_dir = pendulum_smoke_run
    out = tmp_path / "sensitivity.json"
    proc = subprocess.run([*COMMAND, str(run_dir), "--states", "50", "--out", str(out)],
                          capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    record = json.loads(out.read_text())
    assert record["data"] == "expert" and record["seeds"] == [0] and record["states"] == 50 and record["observation_levels"] == [0.01, 0.03, 0.1]
    figures = record["per_seed"]["0"]
    assert set(figures) == {"bc", "noisebc", "ccil"}
    assert all(v >= 0 and v == v for f in figures.values() for v in f.values())
    assert "| pendulum_cont | our expert | 0 | CCIL | " in proc.stdout
    # seeds measured in another run directory of the same run key are kept; another key is refused
    record["per_seed"]["7"] = figures
    out.write_text(json.dumps(record))
    again = subprocess.run([*COMMAND, str(run_dir), "--states", "50", "--out", str(out)],
                           capture_output=True, text=True, cwd=REPO_ROOT)
    assert again.returncode == 0, again.stderr[-3000:]
    merged = json.loads(out.read_text())
    assert merged["seeds"] == [0, 7] and merged["per_seed"]["0"] == figures  # a seed's figures are reproducible
    assert "| pendulum_cont | our expert | 0, 7 | CCIL | " in again.stdout
    out.write_text(json.dumps({**merged, "run_key": "another"}))
    refused = subprocess.run([*COMMAND, str(run_dir), "--states", "50", "--out", str(out)],
                             capture_output=True, text=True, cwd=REPO_ROOT)
    assert refused.returncode != 0 and refused.stderr.strip().startswith("error: the existing file")


def test_a_directory_that_is_not_a_run_is_refused_in_one_line(tmp_path):
    proc = subprocess.run([*COMMAND, str(tmp_path)], capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode != 0
    assert proc.stderr.strip().splitlines() == [f"error: {tmp_path / '.hydra' / 'config.yaml'} not found (nor results.json): "
                                                "RUN_DIR must be a ccil_rl run directory"]
