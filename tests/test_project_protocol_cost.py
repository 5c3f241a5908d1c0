"""scripts/project_protocol_cost.py: the full protocol's core-hours from one measured seed per domain."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from conftest import REPO_ROOT

_spec = importlib.util.spec_from_file_location("project_protocol_cost", REPO_ROOT / "scripts" / "project_protocol_cost.py")
projector = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(projector)


def _write(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))


def _committed(seeds: int, **stages: float) -> dict:
    return {"seeds": list(range(seeds)), "timings_s": {**stages, "total": sum(stages.values())}}


def _side_by_side(task: str, **stages: float) -> dict:
    return {"cases": [{"name": f"{task}_{stage}", "ours": seconds, "reference": 1.0} for stage, seconds in
                      {**stages, "total": sum(stages.values())}.items()]}


@pytest.fixture
def results_dir(tmp_path) -> Path:
    # representative: 10 s dynamics / 100 s policies a seed now, 1 s / 10 s a seed in its committed row
    _write(tmp_path / "benchmarks" / "end_to_end_pendulum_cont.json",
           _side_by_side("pendulum_cont", dynamics=10.0, policies=100.0))
    _write(tmp_path / "pendulum_cont.json", _committed(10, dynamics=10.0, policies=100.0))
    # a row twice the representative's dynamics and three times its policies per seed, over 5 seeds
    _write(tmp_path / "pendulum_disc.json", _committed(5, dynamics=10.0, policies=150.0))
    return tmp_path


def test_a_row_takes_its_representatives_measured_seed_scaled_stage_by_stage_by_their_committed_ratio(results_dir):
    rows = {r["row"]: r for r in projector.projection(results_dir)["rows"]}
    assert rows["pendulum_disc"]["projected_seed_s"] == pytest.approx({"dynamics": 20.0, "policies": 300.0})
    assert rows["pendulum_disc"]["projected_core_h"] == pytest.approx(10 * 320.0 / 3600)
    assert rows["pendulum_cont"]["projected_seed_s"] == pytest.approx({"dynamics": 10.0, "policies": 100.0})
    by_stage = projector.projection(results_dir)["projected_core_h_by_stage"]
    assert by_stage["policies"] == pytest.approx(10 * (300.0 + 100.0 + 100.0) / 3600)  # f1tenth: the representative and by_stage["labels"] == 0.0


def test_a_stage_the_row_never_recorded_is_scaled_by_the_totals_ratio(results_dir):
    _write(results_dir / "pendulum_disc.json", {"seeds": [0, 1, 2, 3, 4], "timings_s": {"policies": 550.0}})
    (row,) = [r for r in projector.projection(results_dir)["rows"] if r["row"] == "pendulum_disc"]
    # totals per seed: row 110, representative 11 -> the dynamics stage at 10x the representative's
    assert row["projected_seed_s"]["dynamics"] == pytest.approx(100.0)
    assert "dynamics by the totals' ratio" in row["scaled"]


def test_a_row_without_a_measured_representative_is_listed_not_guessed(results_dir):
    result = projector.projection(results_dir)
    assert "hopper" in result["rows_without_a_measured_representative"]
    assert "hopper" not in {r["row"] for r in result["rows"]}


def test_only_a_held_out_protocol_row_shows_recorded_core_hours(results_dir):
    assert all(r["recorded_core_h"] is None for r in projector.projection(results_dir)["rows"])
    held_out = {**_committed(10, dynamics=360.0, policies=3240.0), "protocol": {"record": "results/selection/x.json"}}
    _write(results_dir / "pendulum_cont.json", held_out)
    result = projector.projection(results_dir)
    (row,) = [r for r in result["rows"] if r["row"] == "pendulum_cont"]
    assert row["recorded_core_h"] == pytest.approx(1.0) and result["rows_recorded"] == 1


def test_the_ratios_come_from_the_rows_given_so_a_replaced_row_does_not_move_the_projection(results_dir):
    before = projector.committed_rows(results_dir)
    first = projector.projection(results_dir)
    held_out = {**_committed(10, dynamics=90.0, policies=2000.0), "protocol": {"record": "x"}}  # other settings
    _write(results_dir / "pendulum_cont.json", held_out)
    again = projector.projection(results_dir, scaled_by=before)
    assert again["projected_core_h"] == pytest.approx(first["projected_core_h"])
    assert projector.projection(results_dir)["projected_core_h"] != pytest.approx(first["projected_core_h"])
    assert again["rows_recorded"] == 1  # the recorded column reads the rows as they are now


def test_a_results_folder_without_benchmarks_stops_with_one_line(tmp_path):
    with pytest.raises(SystemExit, match="--results: .* has no benchmarks/ folder"):
        projector.main(["--results", str(tmp_path)])


def test_a_recorded_row_counts_its_cpu_seconds_where_it_has_them(results_dir):
    held_out = {**_committed(10, dynamics=360.0, policies=3240.0), "protocol": {"record": "x"},
                "cpu_timings_s": {"dynamics": 300.0, "policies": 1500.0, "seeds_total": 1800.0}}  # paused: wall > CPU
    _write(results_dir / "pendulum_cont.json", held_out)
    (row,) = [r for r in projector.projection(results_dir)["rows"] if r["row"] == "pendulum_cont"]
    assert row["recorded_core_h"] == pytest.approx(0.5)


def test_a_held_out_row_without_a_measured_representative_counts_in_the_recorded_total_only(results_dir):
    held_out = {**_committed(10, dynamics=360.0, policies=3240.0), "protocol": {"record": "x"}}
    _write(results_dir / "hopper.json", held_out)
    result = projector.projection(results_dir)
    assert result["rows_recorded_not_projected"] == [{"row": "hopper", "recorded_core_h": pytest.approx(1.0)}]
    assert result["recorded_core_h"] == pytest.approx(1.0) and result["rows_recorded"] == 1
    assert "hopper" in result["rows_without_a_measured_representative"]
    assert "| hopper | (not yet) | | 1.00 |" in projector.table(result)


def test_rows_still_to_run_are_scaled_by_how_their_representatives_recorded_rows_came_out(results_dir):
    # projected: pendulum_cont 10 x 110 s, pendulum_disc 10 x 320 s; recorded pendulum_cont at twice its projection
    before = projector.committed_rows(results_dir)
    held_out = {**_committed(10, dynamics=200.0, policies=2000.0), "protocol": {"record": "x"}}
    _write(results_dir / "pendulum_cont.json", held_out)
    result = projector.projection(results_dir, scaled_by=before)
    (ratio,) = result["calibration"].values()
    assert ratio["rows"] == ["pendulum_cont"] and ratio["ratio"] == pytest.approx(2.0)
    pending = result["still_to_run"]
    assert "pendulum_cont" not in pending["rows"] and {"pendulum_disc", "f1tenth"} <= set(pending["rows"])
    disc_and_f1tenth = 10 * (320.0 + 110.0) / 3600  # f1tenth: the representative's own seed
    assert pending["projected_core_h"] == pytest.approx(disc_and_f1tenth)
    assert pending["at_pooled_ratio_core_h"] == pytest.approx(2 * disc_and_f1tenth)
    assert pending["unscaled_rows"] == []
    assert "Still to run: 2 rows" in projector.table(result)
