"""Demonstrations or labels that do not fit in memory stop before anything is collected or trained, in one line."""
from __future__ import annotations

import pytest

from ccil_rl.data import memory
from ccil_rl.errors import DataError
from ccil_rl.tasks import get_task


def test_a_count_that_does_not_fit_names_the_field_and_how_much_it_needs():
    one_shot = memory.collection_bytes(5000, 4800, 458.0, 199.0, chunk_episodes=5000)
    with pytest.raises(DataError) as err:
        memory.check_demonstrations_fit(5000, 4800, one_shot, available=8 * 2**30)
    message = str(err.value)
    assert "\n" not in message and message.startswith("task.demos: 5000 demonstrations of 4800 steps")
    assert "26.6 GiB" in message and "8.0 GiB is available" in message


def test_collecting_in_chunks_needs_the_set_and_one_chunk_not_the_whole_rollout():
    """The Table 3 drone count (5000 episodes of 4800 steps): 26.6 GiB in one rollout, 5.8 GiB in chunks of 250."""
    chunked = memory.collection_bytes(5000, 4800, 458.0, 199.0, chunk_episodes=250)
    assert chunked == int(250 * 4800 * 458.0 * memory.COLLECTION_OVERHEAD + 5000 * 4800 * 199.0)
    assert f"{chunked / 2**30:.1f}" == "5.8"
    assert memory.check_demonstrations_fit(5000, 4800, chunked, available=8 * 2**30) == chunked
    # a count within one chunk is the one-shot collection, with no second copy of the set
    assert memory.collection_bytes(10, 100, 400.0, 150.0, 250) == int(10 * 100 * 400.0 * memory.COLLECTION_OVERHEAD)
    assert memory.check_demonstrations_fit(10**6, 10**4, 2**50, available=None) == 2**50  # unknown: not checked


def test_a_stored_transition_counts_the_ted_row_of_the_drone():
    env = get_task("drone_hover").make_env(1, 0)
    assert memory.transition_bytes(env) == 21 * 4 * 2 + 4 * 4 + 4 + 3 + 8  # observations, action, reward, flags, id


def test_rollout_bytes_per_step_counts_what_the_env_writes():
    env = get_task("drone_hover").make_env(1, 0)
    per_step = memory.rollout_bytes_per_step(env)
    assert 21 * 4 * 2 < per_step < 4096  # at least observation and next observation as float32


def test_the_pipeline_stops_before_collecting_a_count_that_does_not_fit(monkeypatch):
    from ccil_rl.run import stages
    from test_cli import compose_cfg

    monkeypatch.setattr(memory, "available_memory", lambda: 2**30)
    monkeypatch.setattr(stages, "collect_in_chunks", lambda *a, **k: pytest.fail("collected anyway"))
    cfg = compose_cfg("task=drone_hover", "task.demos=5000", "progress=false")
    with pytest.raises(DataError, match=r"^task.demos: 5000 demonstrations"):
        stages.prepare_demonstrations(cfg, get_task("drone_hover"))


def test_a_label_set_counts_every_draw_of_every_labelled_transition():
    from omegaconf import OmegaConf

    disturbed = OmegaConf.create({"mode": "disturbed_action", "num_draws": 20, "max_transitions": None})
    assert memory.label_count(2_400_000, disturbed) == 48_000_000
    assert memory.label_count(2_400_000, OmegaConf.merge(disturbed, {"max_transitions": 240_000})) == 4_800_000
    backtrack = OmegaConf.create({"mode": "backtrack", "num_draws": 20, "max_transitions": None})
    assert memory.label_count(2_400_000, backtrack) == 2_400_000  # one label a transition, whatever num_draws says
    assert memory.label_row_bytes(21, 4) == 202  # the drone's label rows


def test_the_pipeline_stops_before_training_on_labels_that_do_not_fit(monkeypatch, tmp_path):
    from ccil_rl.config import compose_config
    from ccil_rl.errors import DoesNotFitError
    from ccil_rl.run import run, stages

    monkeypatch.setattr(memory, "available_memory", lambda: 2**20)  # 1 MiB: a smoke demo set fits, its labels not
    monkeypatch.setattr(stages, "train_dynamics", lambda *a, **k: pytest.fail("trained anyway"))
    cfg = compose_config(["task=pendulum_cont", "budget=smoke", "labels=disturbed_action", "progress=false",
                          "logger.backend=none"])
    with pytest.raises(DoesNotFitError, match=r"^labels.max_transitions: .* M labels need about .* GiB"):
        run(cfg, tmp_path / "run")
    assert not (tmp_path / "run" / "seeds").exists()
