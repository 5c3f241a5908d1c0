"""Bounded scores: one diverging episode moves the mean return but not the median or the diverged share."""
from __future__ import annotations

import json
import math
import shutil

import pytest

from ccil_rl.bounded_scores import bounded_scores, diverged
from ccil_rl.domains.drone import DIVERGENCE_REWARD
from ccil_rl.report.bounded import bounded_table
from ccil_rl.report.load import load_results
from ccil_rl.report.names import pct
from ccil_rl.tasks import get_task

from conftest import REPO_ROOT


def test_one_diverging_episode_decides_the_mean_but_not_the_median():
    seeds = [{"returns": [-10.0, -12.0, -11.0], "success": [1.0, 1.0, 0.0]},
             {"returns": [-9.0, -1e9], "success": [1.0, 0.0]}]
    score = bounded_scores(seeds, divergence_reward=-10.0, steps=100)
    assert score["return_median"] == -11.0
    assert score["diverged_fraction"] == pytest.approx(1 / 5)
    assert score["success_rate"] == pytest.approx(3 / 5) and score["episodes"] == 5


def test_the_threshold_scales_with_the_episode_length_and_a_non_finite_return_diverged():
    assert diverged([-999.0, -1001.0, math.nan, -math.inf], -10.0, 100) == [False, True, True, True]
    assert diverged([-1001.0], -10.0, 1000) == [False]


def test_without_a_divergence_threshold_or_success_metric_those_scores_are_none():
    score = bounded_scores([{"returns": [1.0, 2.0], "success": None}], divergence_reward=None, steps=10)
    assert score["diverged_fraction"] is None and score["success_rate"] is None and score["return_median"] == 1.5
    with pytest.raises(ValueError, match="no episodes"):
        bounded_scores([{"returns": []}], divergence_reward=None, steps=10)


def test_the_drone_tasks_declare_divergence_and_the_others_do_not():
    for name in ("drone_hover", "drone_circle", "drone_flythrough"):
        assert get_task(name).divergence_reward == DIVERGENCE_REWARD
    assert get_task("hopper").divergence_reward is None and get_task("pendulum_cont").divergence_reward is None


def _bc_share(raw) -> float:
    return bounded_scores([json.loads(p.read_text())["methods"]["bc"] for p in raw.glob("seed*.json")],
                          divergence_reward=DIVERGENCE_REWARD, steps=4800)["diverged_fraction"]


def test_the_report_scores_each_drone_row_from_its_per_seed_records(tmp_path):
    results, raw = tmp_path / "results", tmp_path / "results" / "raw" / "drone_hover"
    shutil.copytree(REPO_ROOT / "results" / "raw" / "drone_hover", raw)
    for name in ("drone_hover", "hopper"):
        shutil.copy(REPO_ROOT / "results" / f"{name}.json", results / f"{name}.json")
    rows = [line for line in bounded_table(load_results(results), results) if line.startswith("- ")]
    assert len(rows) == 1 and rows[0].startswith("- drone_hover")  # hopper declares no divergence
    before = _bc_share(raw)
    episodes = [json.loads(p.read_text())["methods"]["bc"]["success"] for p in raw.glob("seed*.json")]
    success = sum(map(sum, episodes)) / sum(map(len, episodes))  # pooled over every episode of every seed
    assert f"BC {pct(success)} success, median" in rows[0] and f"{pct(before)} diverged; NoiseBC" in rows[0]
    # every BC episode of the first seed diverges: the share rises by that seed's episodes that had not
    path = sorted(raw.glob("seed*.json"))[0]
    record = json.loads(path.read_text())
    returns = record["methods"]["bc"]["returns"]
    changed = sum(not flag for flag in diverged(returns, DIVERGENCE_REWARD, 4800))
    record["methods"]["bc"]["returns"] = [-1e12] * len(returns)
    path.write_text(json.dumps(record))
    episodes = sum(len(json.loads(p.read_text())["methods"]["bc"]["returns"]) for p in raw.glob("seed*.json"))
    assert changed > 50 and _bc_share(raw) == pytest.approx(before + changed / episodes)
    row = [line for line in bounded_table(load_results(results), results) if line.startswith("- ")][0]
    assert f"{pct(before + changed / episodes)} diverged; NoiseBC" in row and row != rows[0]
