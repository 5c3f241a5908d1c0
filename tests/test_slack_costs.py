"""The slack_costs diagnostic restores a slack model from its Trainer checkpoint and says what its costs are made of."""
from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from ccil_rl.config import compose_config
from ccil_rl.diagnose.slack_costs import slack_costs, trained_slack_loss, transition_sample
from ccil_rl.errors import SavedRunError
from ccil_rl.run.factories import make_dynamics_training
from ccil_rl.run.stages import train_dynamics

from conftest import REPO_ROOT, make_transitions


def _slack_config(*overrides: str):
    return compose_config(["task=pendulum_cont", "dynamics=slack", "dynamics.hidden=[16,16]", "dynamics.batch_size=64",
                           *overrides]).dynamics


def test_the_diagnostic_restores_the_slack_its_trainer_trained_and_finds_the_recorded_kept_share(tmp_path):
    train, validation = make_transitions(512, seed=0), make_transitions(128, seed=1)
    dcfg = _slack_config("dynamics.continuity.cost=0.05")
    checkpoint = tmp_path / "seed0" / "dynamics"
    model, figures = train_dynamics(train, validation, dcfg, seed=0, max_steps=60, progress=False,
                                    checkpoint_dir=checkpoint)
    loss = trained_slack_loss(checkpoint, train, dcfg)
    restored = loss.model.state_dict()
    assert all(torch.equal(restored[k], v) for k, v in model.state_dict().items())
    assert slack_costs(loss, train)["kept_fraction"] == pytest.approx(figures["slack_kept_fraction"])


def test_a_model_predicting_the_mean_residual_leaves_each_varying_dimension_unexplained_and_a_constant_one_none():
    data = make_transitions(2048, d=3, seed=2)
    data["next", "observation"][:, 2] = data["observation"][:, 2] + 0.5  # a residual the data holds constant
    _, loss, _ = make_dynamics_training(data, _slack_config())
    with torch.no_grad():
        loss.model.net[-1].weight.zero_()
        loss.model.net[-1].bias.zero_()  # normalised prediction 0: the mean residual
    figures = slack_costs(loss, data)
    first, second, constant = figures["unexplained_variance"]
    assert first == pytest.approx(1.0, abs=1e-4) and second == pytest.approx(1.0, abs=1e-4) and constant is None
    assert figures["squared_error"]["p50"] > 0 and figures["beta"] == 0.1


def test_transition_samples_are_drawn_by_the_seed_without_replacement():
    data = make_transitions(300, seed=3)
    a, b, c = (transition_sample(data, 100, s) for s in (0, 0, 1))
    assert torch.equal(a["observation"], b["observation"]) and not torch.equal(a["observation"], c["observation"])
    assert transition_sample(data, 1000, 0).shape[0] == 300
    assert torch.unique(a["observation"], dim=0).shape[0] == 100


def test_a_folder_without_a_trainer_checkpoint_is_a_one_line_error(tmp_path):
    with pytest.raises(SavedRunError, match="is not a Trainer checkpoint"):
        trained_slack_loss(tmp_path, make_transitions(64), _slack_config())
    proc = subprocess.run([sys.executable, "-m", "ccil_rl.diagnose", "slack_costs", str(tmp_path)],
                          cwd=REPO_ROOT, capture_output=True, text=True)
    assert proc.returncode != 0 and proc.stderr.strip().splitlines()[-1] == "error: --checkpoints DIR is required with RUN_DIR"
