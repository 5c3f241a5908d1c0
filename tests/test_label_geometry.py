"""python -m ccil_rl.diagnose label_geometry: exact figures on hand-placed labels, and a run directory end to end."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest
import torch
from tensordict import TensorDict

from ccil_rl.diagnose import label_geometry
from conftest import REPO_ROOT

COMMAND = [sys.executable, "-m", "ccil_rl.diagnose", "label_geometry"]


def test_a_label_next_to_the_previous_expert_state_is_found_with_its_slope():
    # one episode moving along x with actions 0, 1, 2, 3, and a second episode far away
    states = torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [50.0, 50.0], [51.0, 50.0]])
    actions = torch.tensor([[0.0], [1.0], [2.0], [3.0], [0.0], [0.0]])
    demos = TensorDict({"observation": states, "action": actions, "episode": torch.tensor([0, 0, 0, 0, 1, 1])}, [6])
    # BackTrack-like labels: source t keeps a*_t at a state 0.8 back towards s*_{t-1}
    source = torch.tensor([1, 2, 3, 4])
    labels = TensorDict({"observation": states[source] - torch.tensor([0.8, 0.0]), "action": actions[source],
                         "source_index": source, "accepted": torch.tensor([True, True, True, False])}, [4])
    figures = label_geometry.geometry(labels, demos, 10, torch.Generator().manual_seed(0))
    assert figures["labels"] == 3 and figures["nearest_is_previous_fraction"] == 1.0
    assert figures["distance_to_source_p50"] == pytest.approx(0.8)
    assert figures["distance_to_nearest_other_p50"] == pytest.approx(0.2)
    assert figures["label_slope_p50"] == pytest.approx(1.0 / 0.2)  # a*_t against a*_{t-1} over 0.2
    assert figures["expert_slope_p50"] == pytest.approx(1.0) and figures["expert_slope_p90"] == pytest.approx(1.0)


def test_a_run_directory_gives_figures_per_seed_and_merges(tmp_path, pendulum_smoke_run):
    run_dir = tmp_path / "run"
    shutil.copytree(pendulum_smoke_run, run_dir)  # its seed file is changed below
    out = tmp_path / "geometry.json"
    command = [*COMMAND, str(run_dir), "--labels", "200", "--out", str(out)]
    proc = subprocess.run(command, capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    record = json.loads(out.read_text())
    assert record["data"] == "expert" and record["seeds"] == [0] and record["labels_per_seed"] == 200
    assert record["run_key"] == json.loads((run_dir / "seeds" / "seed0.json").read_text())["config_hash"]
    figures = record["per_seed"]["0"]
    assert 0 < figures["labels"] <= 200 and 0.0 <= figures["nearest_is_previous_fraction"] <= 1.0
    assert 0 < figures["label_slope_p50"] <= figures["label_slope_p90"]
    assert "| pendulum_cont | our expert | 0 | " in proc.stdout
    record["per_seed"]["7"] = figures
    out.write_text(json.dumps(record))
    again = subprocess.run(command, capture_output=True, text=True, cwd=REPO_ROOT)
    assert again.returncode == 0, again.stderr[-3000:]
    merged = json.loads(out.read_text())
    assert merged["seeds"] == [0, 7] and merged["per_seed"]["0"] == figures  # reproducible
    # labels that no longer match the run's record are refused in one line
    seed_file = run_dir / "seeds" / "seed0.json"
    seed = json.loads(seed_file.read_text())
    seed["labels"]["accepted"] += 1
    seed_file.write_text(json.dumps(seed))
    refused = subprocess.run(command, capture_output=True, text=True, cwd=REPO_ROOT)
    assert refused.returncode != 0 and "Traceback" not in refused.stderr  # after the progress bar, one line
    assert refused.stderr.strip().splitlines()[-1].startswith("error: seed 0: accepted labels ")


def test_a_directory_that_is_not_a_run_is_refused_in_one_line(tmp_path):
    proc = subprocess.run([*COMMAND, str(tmp_path)], capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode != 0
    assert proc.stderr.strip() == f"error: {tmp_path / '.hydra' / 'config.yaml'} not found (nor results.json): RUN_DIR must be a ccil_rl run directory"
