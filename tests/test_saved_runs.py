"""ccil_rl.saved_runs: a finished run directory read back, and one-line errors for what it lacks or contradicts."""
from __future__ import annotations

import json
import shutil

import pytest
import torch
import yaml

from ccil_rl.errors import SavedRunError
from ccil_rl.saved_runs import (check_regenerated_labels, load_run_directory, load_saved_policy,
                                regenerate_saved_labels, run_identity, saved_seeds)


def test_a_finished_run_reads_back_with_the_labels_it_recorded(pendulum_smoke_run):
    cfg, task, demos = load_run_directory(pendulum_smoke_run, learned_dynamics=True)
    recorded = json.loads((pendulum_smoke_run / "seeds" / "seed0.json").read_text())
    assert task.name == "pendulum_cont" and run_identity(cfg, task, demos)["run_key"] == recorded["config_hash"]
    assert saved_seeds(pendulum_smoke_run, "dynamics") == saved_seeds(pendulum_smoke_run, "ccil", [0]) == [0]
    labels = regenerate_saved_labels(pendulum_smoke_run, cfg, task, demos, 0)
    assert int(labels["accepted"].sum()) == recorded["labels"]["accepted"]
    policy = load_saved_policy(pendulum_smoke_run / "seed0_ccil.pt", cfg, task, demos["observation"])
    assert not policy.training and torch.isfinite(policy(demos[:4].select("observation"))["action"]).all()


def test_what_a_run_directory_lacks_is_one_line(tmp_path, pendulum_smoke_run):
    with pytest.raises(SavedRunError, match=r"config\.yaml not found \(nor results\.json\): RUN_DIR must be a ccil_rl run directory$"):
        load_run_directory(tmp_path)
    run = tmp_path / "run"
    shutil.copytree(pendulum_smoke_run / ".hydra", run / ".hydra")
    with pytest.raises(SavedRunError, match=r"demos\.npz not found: the run directory has not saved"):
        load_run_directory(run)
    shutil.copy(pendulum_smoke_run / "demos.npz", run / "demos.npz")
    with pytest.raises(SavedRunError, match=rf"^no saved seed<N>_dynamics\.pt in {run}$"):
        saved_seeds(run, "dynamics")
    shutil.copy(pendulum_smoke_run / "seed0_dynamics.pt", run / "seed0_dynamics.pt")
    with pytest.raises(SavedRunError, match=r"for seeds \[3, 7\]$"):
        saved_seeds(run, "dynamics", [7, 0, 3])
    cfg, task, demos = load_run_directory(run)
    with pytest.raises(SavedRunError, match=r"seed0\.json not found: the seed's recorded labels are needed"):
        regenerate_saved_labels(run, cfg, task, demos, 0)
    config = yaml.safe_load((run / ".hydra" / "config.yaml").read_text())
    config["labels"]["dynamics"] = "true"
    (run / ".hydra" / "config.yaml").write_text(yaml.safe_dump(config))
    with pytest.raises(SavedRunError, match=r"^the run's labels use labels\.dynamics=true, not a saved model$"):
        load_run_directory(run, learned_dynamics=True)


def test_a_run_made_without_hydra_reads_back_from_its_results_json(tmp_path, pendulum_smoke_run):
    """A selection's candidate runs (``ccil_rl.run.run`` called directly) have no ``.hydra/``: their config is
    read from ``results.json``, so the diagnostics measure development-seed runs too."""
    run = tmp_path / "candidate"
    shutil.copytree(pendulum_smoke_run, run, ignore=shutil.ignore_patterns(".hydra"))
    cfg, task, demos = load_run_directory(run, learned_dynamics=True)
    expected, _, _ = load_run_directory(pendulum_smoke_run)
    assert run_identity(cfg, task, demos) == run_identity(expected, task, demos)


def test_regenerated_labels_that_differ_from_the_recorded_ones_are_refused():
    recorded = {"generated": 10, "accepted": 8, "distance_mean": 0.5}
    check_regenerated_labels(recorded, {**recorded, "distance_mean": 0.50001}, seed=3)  # within 1e-4 relative
    with pytest.raises(SavedRunError, match=r"^seed 3: accepted labels 7 differ from the recorded 8$"):
        check_regenerated_labels(recorded, {**recorded, "accepted": 7}, seed=3)
    with pytest.raises(SavedRunError, match=r"^seed 3: mean label distance 0\.6 differs from the recorded 0\.5$"):
        check_regenerated_labels(recorded, {**recorded, "distance_mean": 0.6}, seed=3)
