"""python -m ccil_rl.diagnose input_scales: the noise in a policy's input units on a hand-made case, and a run
directory end to end."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch

from ccil_rl.diagnose import input_scales
from conftest import REPO_ROOT

COMMAND = [sys.executable, "-m", "ccil_rl.diagnose", "input_scales"]


def test_noise_on_a_dimension_the_expert_holds_constant_is_counted_in_the_policys_own_units():
    expert_std = torch.tensor([0.5, 0.0, 0.0])  # the last two never vary in the demonstrations
    fitted_on_labels = torch.tensor([0.5, 1e-4, 2e-4])  # the spread labels gave them
    figures = input_scales.scale_figures(fitted_on_labels, expert_std, noise=3e-4)
    assert figures["constant_dimensions"] == 2 and figures["dimensions"] == 3
    assert figures["constant_noise_units_max"] == pytest.approx(3.0)  # 3e-4 / 1e-4
    assert figures["constant_noise_units_p50"] == pytest.approx(1.5)  # of 3 and 1.5, the lower: torch's median
    assert figures["varying_noise_units_p50"] == pytest.approx(6e-4)
    as_bc = input_scales.scale_figures(torch.tensor([0.5, 1.0, 1.0]), expert_std, noise=3e-4)
    assert as_bc["constant_noise_units_max"] == pytest.approx(3e-4)  # scale 1: the noise stays its raw size
    assert "constant_scale_p50" not in input_scales.scale_figures(torch.ones(1), torch.ones(1), 3e-4)


def test_a_run_directory_gives_each_policys_scales_and_validation_returns_with_and_without_the_noise(
        tmp_path, pendulum_smoke_run):
    out = tmp_path / "scales.json"
    proc = subprocess.run([*COMMAND, str(pendulum_smoke_run), "--episodes", "2", "--out", str(out)],
                          capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    record = json.loads(out.read_text())
    assert record["seeds"] == [0] and record["episodes"] == 2
    figures = record["per_seed"]["0"]
    assert set(figures) == {"bc", "noisebc", "ccil"}
    for method in figures.values():
        assert method["dimensions"] == 3 and method["constant_dimensions"] == 0
        assert {"return_perturbed", "return_clean", "success_perturbed", "success_clean"} <= set(method)
    assert "| pendulum_cont | our expert | 0 | CCIL | 0 of 3 | – / " in proc.stdout
    missing = subprocess.run([*COMMAND, str(pendulum_smoke_run), "--seeds", "5"], capture_output=True, text=True,
                             cwd=REPO_ROOT)
    assert missing.returncode != 0 and missing.stderr.strip().startswith("error: no saved seed<N>_<method>.pt policy")
