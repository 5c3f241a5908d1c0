"""Data-efficiency curves (``python -m ccil_rl.data_curves``): the curve file, its resumption, the report's
figure and its findings."""
from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ccil_rl import data_curves, report
from ccil_rl.curve_schema import Curve
from ccil_rl.methods import METHODS
from ccil_rl.report import data_curves as curve_report
from ccil_rl.report.data_curves import seed_returns

from conftest import REPO_ROOT
from test_report import schema_problems

TINY = ["task=pendulum_cont", "budget=smoke", "seeds=[0]", "budget.eval_episodes=2", "budget.max_policy_steps=5",
        "budget.max_dynamics_steps=5", "budget.max_episode_steps=50", "progress=false", "logger.backend=none",
        "threads=1"]


@pytest.fixture(scope="module")
def smoke_curve(tmp_path_factory) -> tuple[list[str], Path]:
    """A finished two-count smoke curve: its command line and the file it wrote."""
    folder = tmp_path_factory.mktemp("curve")
    argv = [*TINY, "demos=[2,1]", f"dir={folder / 'runs'}", f"out={folder / 'curves' / 'pendulum_cont.json'}"]
    assert data_curves.main(argv) == 0
    return argv, folder / "curves" / "pendulum_cont.json"


def test_a_smoke_curve_file_holds_per_seed_figures_and_the_compute_of_each_count(smoke_curve):
    _, out = smoke_curve
    curve = json.loads(out.read_text())
    assert schema_problems(curve, Curve, "curve") == []
    assert curve["demos"] == [1, 2] and [p["demos"] for p in curve["points"]] == [1, 2]
    assert curve["config"]["task"]["demos"] is None and curve["budget"] == "smoke"
    assert [r["seed"] for r in curve["random"]["per_seed"]] == curve["seeds"] == [0]
    for point in curve["points"]:
        assert point["demonstrations"]["episodes"] == point["demos"]
        assert list(point["methods"]) == list(METHODS)
        assert all([row["seed"] for row in m["per_seed"]] == [0] for m in point["methods"].values())
        compute = point["compute_s"]
        assert compute["seeds_total"] > 0
        assert compute["seeds_total"] == pytest.approx(sum(v for k, v in compute.items() if k != "seeds_total"))
        labels = point["labels"]
        assert len(labels["per_seed"]) == 1 and labels["generated"] >= labels["accepted"] > 0


def test_resuming_a_finished_curve_recomputes_nothing_and_writes_the_same_file(smoke_curve, monkeypatch):
    argv, out = smoke_curve
    before = out.read_bytes()

    def recompute(*args, **kwargs):
        raise AssertionError("a finished curve was recomputed")

    monkeypatch.setattr("ccil_rl.run.run_seed", recompute)
    monkeypatch.setattr(data_curves, "measure_random_reference", recompute)
    assert data_curves.main(argv) == 0
    assert out.read_bytes() == before


def test_a_curve_computes_every_counts_free_seeds_before_it_waits_for_a_seed_another_job_holds(smoke_curve,
                                                                                                    monkeypatch):
    argv, out = smoke_curve
    before = out.read_bytes()
    calls = []
    real_run = data_curves.run

    def run(cfg, run_dir, *, wait=True):
        calls.append((cfg.task.demos, wait))
        if cfg.task.demos == 1 and not wait:
            return None  # another job holds a seed of this count
        return real_run(cfg, run_dir, wait=wait)

    monkeypatch.setattr(data_curves, "run", run)
    assert data_curves.main(argv) == 0
    assert calls == [(1, False), (2, False), (1, True)]
    assert out.read_bytes() == before


def test_the_report_draws_the_curves_and_writes_their_section_only_when_curves_exist(smoke_curve, tmp_path):
    _, out = smoke_curve
    results = tmp_path / "results"
    results.mkdir()
    shutil.copy(REPO_ROOT / "results" / "pendulum_cont.json", results)
    assert report.main([str(results), "--readme", "none"]) == 0
    assert not (results / "curves.png").exists() and "Data-efficiency" not in (results / "README.md").read_text()

    (results / "curves").mkdir()
    shutil.copy(out, results / "curves")
    assert report.main([str(results), "--readme", "none"]) == 0
    assert (results / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (results / "README.md").read_text()
    assert "## Data-efficiency curves" in text and "![data-efficiency curves](curves.png)" in text
    assert "| demos | transitions | BC | NoiseBC | CCIL |" in text
    section = report.readme_section(report.load_results(results), results, has_normalised=False)
    assert "![data-efficiency curves](results/curves.png)" in section


def test_a_held_out_curve_runs_the_recorded_settings_at_every_count_and_marks_the_count_as_varied(tmp_path):
    from ccil_rl.artifacts import write_json
    from ccil_rl.config import compose_config
    from ccil_rl.protocol import record_path, result_settings

    held_out = [*(o for o in TINY if not o.startswith(("budget=", "seeds="))), "budget=paper", "seeds=[100]",
                f"protocol.records={tmp_path / 'records'}"]
    cfg = compose_config(held_out)
    write_json(record_path(cfg), {"protocol": {"settings": result_settings(cfg), "chosen_overrides": []}})
    argv = [*held_out, "demos=[1,2]", f"dir={tmp_path / 'runs'}", f"out={tmp_path / 'curve.json'}"]
    assert data_curves.main(argv) == 0
    marks = [point["protocol"] for point in json.loads((tmp_path / "curve.json").read_text())["points"]]
    assert [m["overridden"] for m in marks] == [None, None]
    assert all(m["varied"] == ["task.demos"] for m in marks if cfg.task.demos not in (1, 2))
    # any other difference from the record still stops the curve before anything trains
    assert data_curves.main([*argv, "policy.lr=0.5"]) == 2


def _hand_made(differences: dict[str, dict[int, list[float]]]) -> Curve:
    """A curve whose CCIL − baseline per-seed returns are ``differences[baseline][count]`` (BC and NoiseBC at 0;
    random 0 and expert 100, so a return of 10 is a normalised 0.1)."""
    counts = sorted(next(iter(differences.values())))
    seeds = list(range(len(differences["bc"][counts[0]])))

    def rows(values: list[float]) -> dict:
        return {"per_seed": [{"seed": s, "return_mean": v, "success_rate": None, "episodes": 10, "optim_steps": 1}
                             for s, v in zip(seeds, values)]}

    points = [{"demos": n, "run_dir": f"demos{n}", "demonstrations": {"episodes": n, "transitions": 10 * n},
               "expert": {"return_mean": 100.0, "success_rate": None, "source": "evaluation"},
               "methods": {"bc": rows([0.0] * len(seeds)), "noisebc": rows([0.0] * len(seeds)),
                           "ccil": rows(differences["bc"][n])},
               "compute_s": {"seeds_total": 1.0}, "environment": {}, "protocol": None} for n in counts]
    for point in points:  # CCIL − NoiseBC as given: NoiseBC = CCIL − difference
        ccil = [r["return_mean"] for r in point["methods"]["ccil"]["per_seed"]]
        point["methods"]["noisebc"] = rows([c - d for c, d in zip(ccil, differences["noisebc"][point["demos"]])])
    return {"version": 1, "task": "toy", "budget": "paper", "seeds": seeds, "demos": counts, "overrides": [],
            "config": {"data": {"source": "expert"}},
            "random": {"task": "toy", "policy": "uniform", "episodes_per_seed": 10, "return_mean": 0.0,
                       "per_seed": [{"seed": s, "return_mean": 0.0, "success_rate": None} for s in seeds]},
            "points": points}


MIXED, UP, FLAT = [5.0, -5.0] * 3, [9.0, 10.0, 11.0] * 2, [0.0] * 6


def test_findings_name_the_first_significant_count_and_where_the_methods_meet_on_a_hand_made_curve():
    curve = _hand_made({"bc": {1: MIXED, 2: UP, 5: UP, 10: MIXED, 25: FLAT},
                        "noisebc": {1: UP, 2: MIXED, 5: FLAT, 10: MIXED, 25: [-x for x in UP]}})
    assert curve_report.findings(curve) == [
        "- toy (our expert): CCIL's advantage over BC is significant at demonstration counts 2, 5 (first at 2); "
        "they meet from 10 demonstrations on (no significant difference at 10 or more).",
        "- toy (our expert): CCIL's advantage over NoiseBC is significant at demonstration counts 1 (first at 1), and "
        "CCIL is significantly worse at 25; they still differ at the largest count, 25.",
    ]
    table = curve_report.curve_table(curve)
    assert table[3].startswith("| 2 | 20 | 0.00 [0.00, 0.00] |") and "| +0.10 (p = 0.03) |" in table[3]
    assert table[3].endswith("| – | 1 |")  # a point without labels, as in curves written before points kept them


def _seed_labels(oracle: float, distance: float) -> dict:
    return {"generated": 4, "converged": 4, "accepted": 2, "label_error_mean": 0.1, "distance_mean": distance,
            "oracle_label_error_mean": oracle, "oracle_label_error_quantiles": None}


def test_the_curve_table_gives_each_counts_labels_oracle_error_as_a_share_of_their_distance():
    curve = _hand_made({"bc": {1: UP, 2: UP}, "noisebc": {1: UP, 2: UP}})
    curve["points"][1]["labels"] = {"generated": 8, "accepted": 4, "label_error_mean": 0.1,
                                    "oracle_label_error_mean": 0.3,
                                    "per_seed": [_seed_labels(0.2, 0.5), _seed_labels(0.4, 1.5)]}
    table = curve_report.curve_table(curve)
    assert table[2].endswith("| – | 1 |") and table[3].endswith("| 0.30 | 1 |")  # 0.3 / mean distance 1.0


def _labels_script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO_ROOT / "scripts" / "curve_labels.py"), *args],
                          capture_output=True, text=True, cwd=REPO_ROOT)


def test_curve_labels_adds_each_points_labels_from_the_seed_records_whose_returns_are_the_curves(tmp_path):
    curve = _hand_made({"bc": {1: [5.0, 6.0], 2: [7.0, 8.0]}, "noisebc": {1: [0.0, 0.0], 2: [0.0, 0.0]}})
    path = tmp_path / "toy.json"
    path.write_text(json.dumps(curve))
    for point in curve["points"]:
        for s in curve["seeds"]:
            record = {"seed": s, "labels": _seed_labels(0.1 * (s + 1), 1.0),
                      "methods": {m: {"return_mean": seed_returns(point, m)[s]} for m in point["methods"]}}
            folder = tmp_path / "seeds" / f"demos{point['demos']}" / "seeds"
            folder.mkdir(parents=True, exist_ok=True)
            (folder / f"seed{s}.json").write_text(json.dumps(record))
    assert _labels_script(str(path), str(tmp_path / "seeds")).returncode == 0
    points = json.loads(path.read_text())["points"]
    assert [p["labels"]["accepted"] for p in points] == [4, 4]
    assert points[0]["labels"]["oracle_label_error_mean"] == pytest.approx(0.15)

    record = tmp_path / "seeds" / "demos2" / "seeds" / "seed1.json"
    changed = json.loads(record.read_text())
    changed["methods"]["ccil"]["return_mean"] = 9.5  # a record of another run than the curve's
    record.write_text(json.dumps(changed))
    failed = _labels_script(str(path), str(tmp_path / "seeds"))
    assert failed.returncode != 0 and failed.stderr.strip().endswith("ccil's return 9.5 is not the curve's 8.0")


def test_with_five_seeds_the_findings_say_no_difference_can_be_significant():
    up = [9.0, 10.0, 11.0, 10.0, 10.0]
    curve = _hand_made({"bc": {1: up, 2: up}, "noisebc": {1: up, 2: [0.0] * 5}})
    lines = curve_report.findings(curve)
    assert lines[0].endswith("significant at no count; the two do not differ significantly at any count (1, 2) "
                             "(CCIL is ahead on every seed at 1, 2).")
    assert lines[1].endswith("the two do not differ significantly at any count (1, 2) (CCIL is ahead on every seed at 1).")


def test_without_significance_the_findings_name_the_counts_won_and_lost_on_every_seed():
    up, down, mixed = [9.0, 10.0, 11.0, 10.0, 10.0], [-1.0] * 5, [5.0, -5.0, 5.0, -5.0, 0.0]
    curve = _hand_made({"bc": {1: down, 2: up, 5: mixed}, "noisebc": {1: mixed, 2: mixed, 5: mixed}})
    lines = curve_report.findings(curve)
    assert lines[0].endswith("(1, 2, 5) (CCIL is ahead on every seed at 2 and behind on every seed at 1).")
    assert lines[1].endswith("the two do not differ significantly at any count (1, 2, 5).")  # a tie is no seed won
    assert lines[-1] == ("- toy (our expert): with 5 seed(s) the test's smallest p-value is 0.062, so no difference "
                         "can be significant at 5%.")


def test_a_count_where_every_method_fails_is_drawn_at_the_floor_with_its_score_written():
    import matplotlib.pyplot as plt
    curve = _hand_made({"bc": {1: [-3000.0] * 5, 2: [10.0] * 5}, "noisebc": {1: [0.0] * 5, 2: [0.0] * 5}})
    fig, ax = plt.subplots()
    curve_report.draw_curve(ax, curve)
    ccil = next(line for line in ax.get_lines() if line.get_label() == "CCIL")
    assert list(ccil.get_ydata()) == [curve_report.FLOOR, 0.1]  # -30 normalised is drawn at the floor
    assert ax.get_ylim()[0] == curve_report.FLOOR - 0.05
    assert [a.get_text() for a in ax.texts] == ["-30", "-30"]  # NoiseBC's score there (CCIL − 0) as well
    plt.close(fig)


def test_a_curve_without_an_expert_score_is_drawn_in_returns(tmp_path):
    curve = _hand_made({"bc": {1: UP, 2: UP}, "noisebc": {1: UP, 2: UP}})
    unanchored = copy.deepcopy(curve)
    for point in unanchored["points"]:
        point["expert"] = {"return_mean": None, "success_rate": None, "source": None}
    assert curve_report.scale(curve).label == "normalised score"
    assert curve_report.scale(unanchored).label == "return per episode"
    (tmp_path / "curves").mkdir()
    (tmp_path / "curves" / "toy.json").write_text(json.dumps(unanchored))
    assert curve_report.plot_data_curves(tmp_path, tmp_path / "curves.png")


@pytest.mark.parametrize("args, message", [
    (["demos=[0,2]"], "error: demos: expected a non-empty list of distinct positive integers"),
    (["demos=[1,1]"], "error: demos: expected a non-empty list of distinct positive integers"),
    (["demos=[0.5]"], "error: demos: expected a non-empty list of distinct positive integers"),
    ([], "error: demos: expected a non-empty list of distinct positive integers"),
    (["demos=[1,"], "error: demos: cannot read"),
    (["demos=[1]", "task.demos=3"], "error: task.demos: set by the curve for each count"),
    (["budget=smoke", "demos=[1,5]"], "error: demos: [5] exceed budget.demos=4 of budget 'smoke'"),
    (["dynamics=bound_selection", "demos=[1]"], "error: dynamics.selection.mode: expected 'fixed' in a curve"),
])
def test_a_bad_count_is_a_one_line_error_naming_the_field(args, message, capsys):
    assert data_curves.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1
