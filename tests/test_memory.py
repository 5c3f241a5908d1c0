"""A demonstration count that does not fit in memory stops before anything is collected, in one line."""
from __future__ import annotations

import pytest

from ccil_rl.data import memory
from ccil_rl.errors import DataError
from ccil_rl.tasks import get_task


def test_a_count_that_does_not_fit_names_the_field_and_how_much_it_needs():
    with pytest.raises(DataError) as err:
        memory.check_demonstrations_fit(5000, 4800, 458.0, available=8 * 2**30)
    message = str(err.value)
    assert "\n" not in message and message.startswith("task.demos: 5000 demonstrations of 4800 steps")
    assert "26.6 GiB" in message and "8.0 GiB is available" in message


def test_a_count_that_fits_passes_and_returns_its_estimate():
    need = memory.check_demonstrations_fit(10, 100, 400.0, available=2**30)
    assert need == int(10 * 100 * 400.0 * memory.COLLECTION_OVERHEAD)
    assert memory.check_demonstrations_fit(10**6, 10**4, 400.0, available=None) > 2**40  # unknown: not checked


def test_rollout_bytes_per_step_counts_what_the_env_writes():
    env = get_task("drone_hover").make_env(1, 0)
    per_step = memory.rollout_bytes_per_step(env)
    assert 21 * 4 * 2 < per_step < 4096  # at least observation and next observation as float32


def test_the_pipeline_stops_before_collecting_a_count_that_does_not_fit(monkeypatch):
    from ccil_rl.run import stages
    from test_cli import compose_cfg

    monkeypatch.setattr(memory, "available_memory", lambda: 2**30)
    monkeypatch.setattr(stages, "collect_demonstrations", lambda *a, **k: pytest.fail("collected anyway"))
    cfg = compose_cfg("task=drone_hover", "task.demos=5000", "progress=false")
    with pytest.raises(DataError, match=r"^task.demos: 5000 demonstrations"):
        stages.prepare_demonstrations(cfg, get_task("drone_hover"))
