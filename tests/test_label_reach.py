"""python -m ccil_rl.diagnose label_reach: exact figures on hand-placed states, and a run directory end to end."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch

from ccil_rl.diagnose import label_reach
from conftest import REPO_ROOT

COMMAND = [sys.executable, "-m", "ccil_rl.diagnose", "label_reach"]


def test_hand_placed_states_give_their_reach_drift_and_coverage():
    expert = torch.tensor([[0.0, 0.0], [10.0, 0.0]])
    # labels 1 and 3 away from their expert states: reach p50 2, p90 2.8 (linear interpolation)
    sources = torch.tensor([[0.0, 0.0], [10.0, 0.0], [0.0, 0.0]])
    labels = sources + torch.tensor([[1.0, 0.0], [0.0, 2.0], [0.0, -3.0]])
    # visited: on an expert state, 1.5 away (within reach, nearest a label), 5 away (beyond, nearest a label)
    visited = {"bc": torch.tensor([[10.0, 0.0], [1.5, 0.0], [0.0, -5.0]])}
    figures = label_reach.reach(visited, expert, labels, sources)
    assert figures["labels"] == 3
    assert figures["label_reach_p50"] == pytest.approx(2.0) and figures["label_reach_p90"] == pytest.approx(2.8)
    bc = figures["methods"]["bc"]
    assert bc["states"] == 3 and bc["drift_p50"] == pytest.approx(1.5) and bc["drift_p90"] == pytest.approx(4.3)
    assert bc["beyond_reach_fraction"] == pytest.approx(1 / 3) and bc["nearer_label_fraction"] == pytest.approx(2 / 3)
    # offsets from the expert mean (5, 0): |5|, |−3.5|, |−5| and 0, 0, |−5| -> medians 5 and 0
    assert bc["input_offset_p50"] == pytest.approx([5.0, 0.0])
    assert bc["input_median"] == pytest.approx([1.5, 0.0]) and figures["expert_mean"] == pytest.approx([5.0, 0.0])
    assert label_reach.largest_input_offsets({"input_scale": [0.5, 1.0], "per_seed": {"0": figures}}, count=1) == [
        "bc: largest median input offsets (dimension: offset; in observation units offset, visited median, expert mean) "
        "0: 5; 2.5, 0.75, 2.5"]


def test_a_run_directory_gives_figures_for_every_policy_and_seed(tmp_path, pendulum_smoke_run):
    out = tmp_path / "reach.json"
    command = [*COMMAND, str(pendulum_smoke_run), "--episodes", "2", "--states", "300",
               "--out", str(out)]
    proc = subprocess.run(command, capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    record = json.loads(out.read_text())
    assert record["data"] == "expert" and record["seeds"] == [0] and (record["episodes"], record["states"]) == (2, 300)
    assert record["run_key"] == json.loads((pendulum_smoke_run / "seeds" / "seed0.json").read_text())["config_hash"]
    figures = record["per_seed"]["0"]
    assert set(figures["methods"]) == {"bc", "noisebc", "ccil"} and figures["labels"] > 0
    for method in figures["methods"].values():
        assert method["states"] == 300  # 2 episodes × 500 steps, 300 drawn
        assert 0 <= method["drift_p50"] <= method["drift_p90"] and 0 <= method["beyond_reach_fraction"] <= 1
    assert "| pendulum_cont | our expert | 0 | " in proc.stdout and "| CCIL |" in proc.stdout
    assert "ccil: largest median input offsets" in proc.stdout
    assert all(len(m["input_offset_p50"]) == 3 for m in figures["methods"].values())  # cos θ, sin θ, θ̇
    again = subprocess.run(command, capture_output=True, text=True, cwd=REPO_ROOT)
    assert again.returncode == 0, again.stderr[-3000:]
    assert json.loads(out.read_text())["per_seed"]["0"] == figures  # reproducible
    shown = subprocess.run([*COMMAND, "--show", str(out)], capture_output=True, text=True, cwd=REPO_ROOT)
    assert shown.returncode == 0 and shown.stdout == proc.stdout.rsplit("-> ", 1)[0]  # the same tables, from the file
    every = subprocess.run([*COMMAND, "--show", str(out), "--top", "3"], capture_output=True, text=True)
    assert every.stdout.count(", ") > shown.stdout.count(", ") - 1 and "ccil:" in every.stdout
    missing = subprocess.run([*command, "--seeds", "0", "5"], capture_output=True, text=True, cwd=REPO_ROOT)
    assert missing.returncode != 0
    assert missing.stderr.strip() == f"error: no saved seed<N>_dynamics.pt in {pendulum_smoke_run} for seeds [5]"


def test_show_needs_a_record_and_excludes_a_run_directory(tmp_path):
    both = subprocess.run([*COMMAND, str(tmp_path), "--show", "x.json"], capture_output=True, text=True)
    assert both.returncode != 0 and both.stderr.strip() == "error: give either RUN_DIR or --show FILE..."
    absent = subprocess.run([*COMMAND, "--show", str(tmp_path / "x.json")], capture_output=True, text=True)
    assert absent.returncode != 0 and absent.stderr.strip() == f"error: {tmp_path / 'x.json'} is missing or not JSON"


def test_a_directory_that_is_not_a_run_is_refused_in_one_line(tmp_path):
    proc = subprocess.run([*COMMAND, str(tmp_path)], capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode != 0
    assert proc.stderr.strip() == f"error: {tmp_path / '.hydra' / 'config.yaml'} not found (nor results.json): RUN_DIR must be a ccil_rl run directory"
