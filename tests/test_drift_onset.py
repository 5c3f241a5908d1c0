"""python -m ccil_rl.diagnose drift_onset: exact window figures on hand-made steps, and a run directory end to end."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import torch

from ccil_rl.diagnose import drift_onset
from conftest import REPO_ROOT

COMMAND = [sys.executable, "-m", "ccil_rl.diagnose", "drift_onset"]


def test_windows_count_only_the_steps_of_episodes_still_running():
    values = torch.tensor([[1.0, 2.0, 3.0, 4.0, 5.0], [10.0, 20.0, 30.0, 40.0, 50.0]])
    alive = torch.tensor([[True, True, True, True, True], [True, True, False, False, False]])
    figures = drift_onset.window_figures({"nearest_expert": values}, alive, window=2)
    assert figures["window_start"] == [0, 2, 4]
    assert figures["ended_fraction"] == [0.0, 0.5, 0.5]
    # window 0: 1, 2, 10, 20 -> median 6, p90 17; window 1: 3, 4 -> 3.5, 3.9; window 2: 5 alone
    assert figures["nearest_expert_p50"] == pytest.approx([6.0, 3.5, 5.0])
    assert figures["nearest_expert_p90"] == pytest.approx([17.0, 3.9, 5.0])
    nothing = drift_onset.window_figures({"action_error": values}, torch.zeros_like(alive), window=5)
    assert math.isnan(nothing["action_error_p50"][0]) and nothing["ended_fraction"] == [1.0]


def test_a_run_directory_gives_windows_for_the_expert_and_every_policy(tmp_path, pendulum_smoke_run):
    out, plot = tmp_path / "onset.json", tmp_path / "onset.png"
    command = [*COMMAND, str(pendulum_smoke_run), "--episodes", "2", "--steps", "30",
               "--window", "10", "--out", str(out)]
    proc = subprocess.run([*command, "--plot", str(plot)], capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert plot.stat().st_size > 0
    record = json.loads(out.read_text())
    assert record["seeds"] == [0] and (record["episodes"], record["steps"], record["window"]) == (2, 30, 10)
    assert record["perturbation"] == {"observation": 0.0, "action": 0.0}  # pendulum_cont evaluates unperturbed
    figures = record["per_seed"]["0"]
    assert set(figures) == {"expert", "bc", "noisebc", "ccil"}
    assert figures["expert"]["action_error_p90"] == [0.0, 0.0, 0.0]  # the expert against itself
    for role in figures.values():
        assert role["window_start"] == [0, 10, 20] and role["ended_fraction"] == [0.0, 0.0, 0.0]
        assert all(0 <= p50 <= p90 for p50, p90 in zip(role["nearest_expert_p50"], role["nearest_expert_p90"]))
        assert all(size > 0 for size in role["action_size_p50"])
    assert "| 0–9 | " in proc.stdout and "CCIL:" in proc.stdout and "perturbation: none" in proc.stdout
    other = subprocess.run([*command[:-4], "--window", "5", "--out", str(out)], capture_output=True, text=True, cwd=REPO_ROOT)
    assert other.returncode != 0
    assert other.stderr.strip().splitlines()[-1] == f"error: the existing file {out} measured another window"
    shown = subprocess.run([*COMMAND, "--show", str(out)], capture_output=True, text=True)
    assert shown.returncode == 0 and shown.stdout == proc.stdout.split("-> ", 1)[0]  # the same tables, from the file
    missing = subprocess.run([*command, "--seeds", "4"], capture_output=True, text=True, cwd=REPO_ROOT)
    assert missing.returncode != 0
    assert missing.stderr.strip().splitlines()[-1] == f"error: no saved seed<N>_ccil.pt in {pendulum_smoke_run} for seeds [4]"


def test_bad_arguments_are_refused_in_one_line(tmp_path):
    both = subprocess.run([*COMMAND, str(tmp_path), "--show", "x.json"], capture_output=True, text=True)
    assert both.returncode != 0 and both.stderr.strip() == "error: give either RUN_DIR or --show FILE..."
    window = subprocess.run([*COMMAND, str(tmp_path), "--window", "0"], capture_output=True, text=True)
    assert window.stderr.strip() == "error: --episodes, --steps and --window must be at least 1"
    not_a_run = subprocess.run([*COMMAND, str(tmp_path)], capture_output=True, text=True)
    assert not_a_run.returncode != 0
    assert not_a_run.stderr.strip() == f"error: {tmp_path / '.hydra' / 'config.yaml'} not found (nor results.json): RUN_DIR must be a ccil_rl run directory"
