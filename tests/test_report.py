"""The report: regenerated from committed JSON alone, deterministic, and it refreshes the README's sections."""
from __future__ import annotations

import copy
import hashlib
import json
import shutil
import types
import typing
from pathlib import Path

import pytest

from ccil_rl import report, schema
from ccil_rl.diagnose.records import LABEL_GEOMETRY, LABEL_REACH, POLICY_SENSITIVITY
from ccil_rl.references import UniformActions
from ccil_rl.report.names import pct

from conftest import REPO_ROOT


@pytest.fixture()
def workspace(tmp_path) -> tuple[Path, Path]:
    results = tmp_path / "results"
    shutil.copytree(REPO_ROOT / "results", results)
    readme = tmp_path / "README.md"
    shutil.copy(REPO_ROOT / "README.md", readme)
    return results, readme


def digest(folder: Path, readme: Path) -> dict[str, str]:
    files = [p for p in folder.rglob("*") if p.is_file()] + [readme]
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


def test_report_is_reproducible_from_the_committed_json(workspace):
    results, readme = workspace
    assert report.main([str(results), "--readme", str(readme)]) == 0
    first = digest(results, readme)
    assert report.main([str(results), "--readme", str(readme)]) == 0
    assert digest(results, readme) == first


def test_committed_report_is_up_to_date(workspace):
    """The committed results/README.md and README sections are what the committed JSON produce."""
    results, readme = workspace
    report.main([str(results), "--readme", str(readme)])
    assert (results / "README.md").read_text() == (REPO_ROOT / "results" / "README.md").read_text()
    assert readme.read_text() == (REPO_ROOT / "README.md").read_text()


def test_table_has_one_row_per_results_file_with_ci_and_normalised_score(workspace):
    results, _ = workspace
    loaded = report.load_results(results)
    table = report.main_table(loaded, results).splitlines()
    assert len(table) == 2 + len(loaded)
    for name, row in zip(loaded, table[2:]):
        r = loaded[name]
        lo, hi = r["methods"]["ccil"]["return_summary"]["ci95"]
        d = report.summary.return_decimals(r)
        assert f"[{lo:.{d}f}, {hi:.{d}f}]" in row
        reference = json.loads((results / "references" / f"{name}.json").read_text())
        expert, source = report.expert_score(r)
        score = report.normalised(r["methods"]["ccil"]["return_mean"], reference["return_mean"], expert)
        suffix = " (vs published expert)" if source == "published D4RL expert" else ""
        assert f"/ {score:.2f}{suffix} |" in row


def test_a_held_out_run_that_overrode_its_selection_record_is_marked_in_the_table(workspace):
    results, _ = workspace
    loaded = report.load_results(results)
    name = next(iter(loaded))
    loaded[name]["protocol"] = {"record": "results/selection/x.json", "overridden": ["policy.lr", "noisebc.sigma"]}
    rows = report.main_table(loaded, results).splitlines()[2:]
    assert sum("(overridden: policy.lr, noisebc.sigma)" in row for row in rows) == 1


def test_a_held_out_run_that_varied_a_recorded_field_on_purpose_names_it_in_the_table(workspace):
    results, _ = workspace
    loaded = report.load_results(results)
    name = next(name for name, r in loaded.items() if not (r.get("protocol") or {}).get("varied"))
    marked = lambda: {row.split(" | ")[0].strip("| ") for row in report.main_table(loaded, results).splitlines()[2:]
                      if "(varied: labels.solver)" in row}
    before = marked()
    loaded[name]["protocol"] = {"record": "results/selection/x.json", "overridden": None, "varied": ["labels.solver"]}
    assert marked() - before == {loaded[name]["task"]}


def test_normalised_score_anchors():
    assert report.normalised(-100.0, -100.0, 50.0) == 0.0
    assert report.normalised(50.0, -100.0, 50.0) == 1.0
    assert report.normalised(1.0, None, 50.0) is None


def test_empty_folder_is_a_one_line_error(tmp_path, capsys):
    assert report.main([str(tmp_path), "--readme", "none"]) == 2
    assert capsys.readouterr().err.startswith("error: no results files")


def test_random_reference_policy_stays_in_the_box_and_is_seeded():
    import torch

    low, high = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 3.0])
    a = UniformActions(low, high, seed=3)(torch.zeros(1000, 5))
    b = UniformActions(low, high, seed=3)(torch.zeros(1000, 5))
    assert torch.equal(a, b) and a.shape == (1000, 2)
    assert (a >= low).all() and (a <= high).all() and a[:, 1].max() > 2.5


def test_references_measured_seed_by_seed_merge_into_the_full_reference(workspace, tmp_path):
    from ccil_rl import references

    results, _ = workspace
    r = report.load_results(results)["pendulum_cont"]
    r["seeds"], r["config"]["budget"]["eval_episodes"] = [100, 101, 102], 2
    full = references.measure_random_reference(r)
    out = tmp_path / "references" / "pendulum_cont.json"
    partial = references.merge_into(out, r, references.measure_random_reference(r, [102]))
    assert partial["seeds_missing"] == [100, 101]
    assert report.load_reference(tmp_path, "pendulum_cont") is None  # never normalise with a partial reference
    merged = references.merge_into(out, r, references.measure_random_reference(r, [101, 100]))
    assert merged == full and report.load_reference(tmp_path, "pendulum_cont") == full
    source = tmp_path / "pendulum_cont.json"
    source.write_text(json.dumps(r))
    assert references.main([str(source), "--seeds", "7"]) == 2


def test_robustness_figures_get_a_table_and_a_plot(workspace, tmp_path):
    """A results file carrying robustness figures (as written with robustness.enabled=true) is reported."""
    results, readme = workspace
    name = "pendulum_cont"
    r = json.loads((results / f"{name}.json").read_text())
    sweep = {"observation_levels": [0.0, 0.1], "observation_return_mean": [-100.0, -300.0], "observation_success_rate": [1.0, 0.5],
             "action_levels": [0.0, 0.1], "action_return_mean": [-100.0, -200.0], "action_success_rate": [1.0, 0.7],
             "kick_levels": [0.0, 3.0], "kick_return_mean": [-100.0, -900.0], "kick_success_rate": [1.0, 0.2]}
    r["robustness"] = {
        "label_action_error": {m: 0.1 * (i + 1) for i, m in enumerate(r["methods"])},
        "label_action_error_caveat": "one corrective action per state",
        "perturbation": {m: dict(sweep) for m in r["methods"]},
        "kicks_per_row": True,
    }
    r["labels"]["certificate_within_bound_fraction"] = 0.97
    (results / f"{name}.json").write_text(json.dumps(r))
    assert report.main([str(results), "--readme", "none"]) == 0
    text = (results / "README.md").read_text()
    assert "## Robustness" in text and "| pendulum_cont | our expert | CCIL | 0.3 | -300 (0.1) | -200 (0.1) | -900 (3) | 97% |" in text
    assert (results / "robustness.png").stat().st_size > 0


def test_success_at_the_last_step_is_reported_where_measured(workspace):
    results, _ = workspace
    loaded = report.load_results(results)
    others = {name: r for name, r in loaded.items() if not name.startswith("metaworld")}
    assert report.final_success_lines(others) == []  # no pendulum, drone, racing or MuJoCo result measures it
    r = loaded["pendulum_cont"]
    for i, block in enumerate([r["expert"], *r["methods"].values()]):
        block["success_rate_at_end"] = 0.25 * i
    assert report.final_success_lines({"pendulum_cont": r}) == [
        "- pendulum_cont: success at the episode's last step (the table counts any step): "
        "Expert 0%, BC 25%, NoiseBC 50%, CCIL 75%."]


def test_the_label_table_gives_the_oracle_error_as_a_share_of_the_distance(workspace):
    from ccil_rl.report.tables import label_table
    results, _ = workspace
    loaded = report.load_results(results)
    header, _, *rows = label_table({"pendulum_cont": loaded["pendulum_cont"], "f1tenth": loaded["f1tenth"]})[2:]
    share = header.split(" | ").index("oracle error ÷ distance")
    labels = loaded["pendulum_cont"]["labels"]
    distance = sum(p["distance_mean"] for p in labels["per_seed"]) / len(labels["per_seed"])
    cells = {row.split(" | ")[0].strip("| "): row.split(" | ")[share] for row in rows}
    assert cells["pendulum_cont"] == f"{labels['oracle_label_error_mean'] / distance:.2f}"
    assert cells["f1tenth"] == "–"  # no simulator to ask: no oracle error


def test_provenance_names_each_machine_with_its_seeds_when_seeds_ran_on_several(workspace):
    results, _ = workspace
    r = report.load_results(results)["pendulum_cont"]
    assert report.machines(r) == r["environment"]["cpu"]  # committed files predate per-seed CPUs
    r["environment"]["seed_cpus"] = {str(s): "cpu A" for s in r["seeds"]}
    assert report.machines(r) == "cpu A"
    r["environment"]["seed_cpus"]["109"] = "cpu B"
    del r["environment"]["seed_cpus"]["108"]
    assert report.machines(r) == ("cpu A (seeds 100, 101, 102, 103, 104, 105, 106, 107); unrecorded (seeds 108); "
                                  "cpu B (seeds 109)")


def test_certificates_get_a_table_with_both_distributions(workspace):
    results, _ = workspace
    loaded = report.load_results(results)
    r = loaded["pendulum_cont"]
    certs = [s["certificate"] for s in r["labels"]["per_seed"]]
    for c, bound in zip(certs, range(len(certs))):
        c["bound"]["p50"], c["measured"]["p50"] = float(bound), 0.5
    certs[0]["undetermined"], certs[0]["true_lipschitz_from"] = 7, "central finite differences of the simulator"
    for c, lipschitz in zip(certs, range(len(certs))):
        c["true_state_lipschitz_mean"] = float(lipschitz)
    lines = report.certificate_table({"pendulum_cont": r})
    assert lines[-1].startswith(f"| pendulum_cont | our expert | 4.3 | {sum(c['labels'] for c in certs)} | 7 | ")
    assert " 0.5 / " in lines[-1] and " 4.5 / " in lines[-1]  # bound p50 averaged over the ten seeds: 0..9
    assert lines[-1].endswith("| 4.5, autograd, central finite differences of the simulator |")  # mean of 0..9
    assert report.certificate_table({"metaworld": {**r, "labels": {"per_seed": [{"accepted": 3}]}}}) == []


def test_a_kick_figure_measured_before_kicks_were_counted_per_row_is_marked_with_a_note(workspace):
    results, _ = workspace
    r = report.load_results(results)["pendulum_cont"]
    sweep = {"observation_levels": [0.0], "observation_return_mean": [-1.0], "observation_success_rate": [None],
             "action_levels": [0.0], "action_return_mean": [-1.0], "action_success_rate": [None],
             "kick_levels": [0.0, 3.0], "kick_return_mean": [-1.0, -900.0], "kick_success_rate": [None, None]}
    r["robustness"] = {"label_action_error": None, "label_action_error_caveat": "",
                       "perturbation": {m: dict(sweep) for m in r["methods"]}}
    before = report.robustness_table({"pendulum_cont": r})
    r["robustness"]["kicks_per_row"] = True
    after = report.robustness_table({"pendulum_cont": r})
    assert [line for line in before if line.startswith("| pendulum_cont")][0].split(" | ")[6] == "-900 (3) †"
    assert before[-1].startswith("† Kicked before each row counted its own steps")
    assert [line for line in after if line.startswith("| pendulum_cont")][0].split(" | ")[6] == "-900 (3)"
    assert not any(line.startswith("†") for line in after)


def test_robustness_rows_say_which_data_the_policies_learned_from(workspace):
    """Two results of one task (our expert's and the paper's data) must not share an unlabelled row."""
    results, _ = workspace
    ours = report.load_results(results)["pendulum_cont"]
    paper = copy.deepcopy(ours)
    paper["config"]["data"]["source"] = "d4rl_paper"
    lines = report.robustness_table({"ours": ours, "paper": paper})
    rows = [line for line in lines if line.startswith("| pendulum_cont |")]
    assert [row.split(" | ")[1:3] for row in rows] == [["our expert", m] for m in ("BC", "NoiseBC", "CCIL")] + [
        ["paper's D4RL", m] for m in ("BC", "NoiseBC", "CCIL")]
    assert rows[2].endswith(f"| {pct(ours['labels']['certificate_within_bound_fraction'])} |")


def test_bound_selection_gets_a_table_and_a_plot(workspace):
    """A results file carrying dynamics_selection records (dynamics=bound_selection) is reported per task."""
    results, _ = workspace
    name = "pendulum_cont"
    r = json.loads((results / f"{name}.json").read_text())

    def candidate(continuity: str, bound: float, **params) -> dict:
        return {"continuity": continuity, **params, "validation_error": bound / 2, "lipschitz_measured": 0.5, "bound": bound}

    def record(chosen: int) -> dict:
        return {"criterion": "0.001 L + (1 + L) eps", "chosen": chosen, "retrained": True, "candidates": [
            candidate("none", 0.9), candidate("sampling", 0.2, lipschitz=2.0, penalty_weight=0.3, sampling_sigma=1e-4),
            candidate("sampling", 0.6, lipschitz=5.0, penalty_weight=0.5, sampling_sigma=5e-4)]}

    r["dynamics_selection"] = [{"seed": s, **record(1 if s < 3 else 2)} for s in range(4)]
    (results / f"{name}.json").write_text(json.dumps(r))
    assert report.main([str(results), "--readme", "none"]) == 0
    text = (results / "README.md").read_text()
    assert "## Dynamics-model selection" in text
    assert ("| pendulum_cont | 3 × 4 seeds | 3–3 | `0.001 L + (1 + L) eps` | L̄=2, λ=0.3, σ=0.0001 (3); L̄=5, λ=0.5, σ=0.0005 (1) | "
            "0.3 | 0.9 | 1.50e-01, 0.500 | yes |") in text
    assert (results / "selection.png").stat().st_size > 0


def test_sensitivity_records_get_one_row_per_method_with_means_over_seeds(tmp_path):
    record = {"task": "metaworld_push", "data": "expert", "observation_levels": [0.01, 0.1], "seeds": [1, 2], "per_seed": {
        str(seed): {m: {"jacobian_norm_mean": base * seed, "expert_action_error_mean": base / 100 * seed,
                        "action_change_mean@0.01": 0.1 * seed, "action_change_mean@0.1": 1.0 * seed}
                    for m, base in (("bc", 10.0), ("ccil", 20.0))}
        for seed in (1, 2)}}
    (tmp_path / "sensitivity").mkdir()
    (tmp_path / "sensitivity" / "metaworld_push.json").write_text(json.dumps(record))
    lines = POLICY_SENSITIVITY.table(tmp_path)
    assert lines[-2:] == ["| metaworld_push | our expert | 1, 2 | BC | 15 | 0.15 | 0.01 / 0.1 | 0.15 / 1.5 |",
                          "| metaworld_push | our expert | 1, 2 | CCIL | 30 | 0.3 | 0.01 / 0.1 | 0.15 / 1.5 |"]  # no NoiseBC row: none measured
    for figures in record["per_seed"]["2"].values():  # a seed measured before the expert-action figure existed
        del figures["expert_action_error_mean"]
    (tmp_path / "sensitivity" / "metaworld_push.json").write_text(json.dumps(record))
    assert POLICY_SENSITIVITY.table(tmp_path)[-1] == "| metaworld_push | our expert | 1, 2 | CCIL | 30 | – | 0.01 / 0.1 | 0.15 / 1.5 |"
    assert POLICY_SENSITIVITY.table(tmp_path / "nothing") == []


def test_label_geometry_records_get_one_row_with_means_over_seeds(tmp_path):
    figures = {"labels": 100, "nearest_is_previous_fraction": 0.9, "distance_to_source_p50": 0.004,
               "distance_to_nearest_other_p50": 0.003, "label_slope_p50": 10.0, "label_slope_p90": 30.0,
               "expert_slope_p50": 5.0, "expert_slope_p90": 15.0}
    record = {"task": "walker2d", "data": "d4rl_paper", "label_mode": "backtrack", "seeds": [1, 2],
              "per_seed": {"1": figures, "2": {**figures, "nearest_is_previous_fraction": 0.8, "label_slope_p90": 40.0}}}
    (tmp_path / "label_geometry").mkdir()
    (tmp_path / "label_geometry" / "walker2d-d4rl_paper.json").write_text(json.dumps(record))
    lines = LABEL_GEOMETRY.table(tmp_path)
    assert lines[-1] == "| walker2d | paper's D4RL | 1, 2 | backtrack, 100 per seed | 85% | 0.004 / 0.003 | 10 / 35 | 5 / 15 |"
    assert lines[-3] == LABEL_GEOMETRY.lines(record)[0]  # the header the kind prints
    assert LABEL_GEOMETRY.table(tmp_path / "nothing") == []


def test_a_record_table_names_its_seeds_so_development_rows_read_apart_from_held_out_ones():
    from ccil_rl.report.names import seed_span

    assert (seed_span([4, 0, 1, 2, 3]), seed_span(list(range(100, 110))), seed_span([0, 1]), seed_span([0, 2, 3])) == \
        ("0–4", "100–109", "0, 1", "0, 2, 3")


def test_label_reach_records_get_one_row_per_method_with_means_over_seeds(tmp_path):
    def seed(reach_p90: float, ccil_beyond: float) -> dict:
        figure = {"states": 50, "drift_p50": 0.5, "drift_p90": 2.0, "beyond_reach_fraction": 0.4,
                  "nearer_label_fraction": 0.1, "validation_return_mean": -1.0}
        return {"labels": 10, "label_reach_p50": 0.1, "label_reach_p90": reach_p90,
                "methods": {"bc": figure, "ccil": {**figure, "beyond_reach_fraction": ccil_beyond}}}

    record = {"task": "drone_flythrough", "data": "expert", "episodes": 10, "states": 50, "seeds": [1, 2],
              "per_seed": {"1": seed(0.2, 0.2), "2": seed(0.4, 0.3)}}
    (tmp_path / "label_reach").mkdir()
    (tmp_path / "label_reach" / "drone_flythrough.json").write_text(json.dumps(record))
    lines = LABEL_REACH.table(tmp_path)
    assert lines[-4] == LABEL_REACH.lines(record)[0]  # the header the kind prints
    assert lines[-2:] == ["| drone_flythrough | our expert | 1, 2 | 0.1 / 0.3 | BC | 0.5 / 2 | 40% | 10% |",
                          "| drone_flythrough | our expert | 1, 2 | 0.1 / 0.3 | CCIL | 0.5 / 2 | 25% | 10% |"]
    assert LABEL_REACH.table(tmp_path / "nothing") == []


def schema_problems(value, hint, where: str = "results") -> list[str]:
    """Where ``value`` (parsed JSON) departs from the type ``hint``: missing required keys, wrong basic types."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is typing.Any:
        return []
    if origin in (typing.Union, types.UnionType):
        found = [schema_problems(value, option, where) for option in args]
        return [] if any(not f for f in found) else min(found, key=len)
    if typing.is_typeddict(hint):
        if not isinstance(value, dict):
            return [f"{where}: {type(value).__name__}, expected {hint.__name__}"]
        missing = [f"{where}.{key}: missing" for key in sorted(hint.__required_keys__ - value.keys())]
        fields = typing.get_type_hints(hint)
        return missing + [p for key, item in value.items() if key in fields
                          for p in schema_problems(item, fields[key], f"{where}.{key}")]
    if origin is dict:
        if not isinstance(value, dict):
            return [f"{where}: {type(value).__name__}, expected a mapping"]
        return [p for key, item in value.items() for p in schema_problems(item, args[1], f"{where}.{key}")]
    if origin is list:
        if not isinstance(value, list):
            return [f"{where}: {type(value).__name__}, expected a list"]
        return [p for i, item in enumerate(value) for p in schema_problems(item, args[0], f"{where}[{i}]")]
    allowed = {float: (int, float), type(None): (type(None),)}.get(hint, (hint,))
    if isinstance(value, bool) and hint is not bool or not isinstance(value, allowed):
        return [f"{where}: {type(value).__name__} {value!r:.40}, expected {getattr(hint, '__name__', hint)}"]
    return []


def test_schema_checker_names_a_missing_key_and_a_wrong_type():
    good = json.loads((REPO_ROOT / "results" / "pendulum_cont.json").read_text())
    assert schema_problems(good, schema.Results) == []
    bad = copy.deepcopy(good)
    del bad["labels"]["accepted"]
    bad["methods"]["bc"]["per_seed"][0]["episodes"] = "20"
    bad["robustness"] = None  # optional, and None where robustness was not measured
    assert schema_problems(bad, schema.Results) == [  # in the document's order
        "results.methods.bc.per_seed[0].episodes: str '20', expected int", "results.labels.accepted: missing"]


@pytest.mark.parametrize("path", sorted((REPO_ROOT / "results").glob("*.json")), ids=lambda p: p.stem)
def test_every_committed_results_file_matches_the_schema(path):
    assert schema_problems(json.loads(path.read_text()), schema.Results) == []


def test_the_paper_against_ours_has_a_row_per_tabled_task_with_both_sides_normalised(workspace):
    from ccil_rl.report.paper_vs_ours import paper_vs_ours_table
    from ccil_rl.report.published import PUBLISHED, PUBLISHED_SUCCESS

    results, _ = workspace
    loaded = report.load_results(results)
    rows = [line for line in paper_vs_ours_table(loaded, results) if line.startswith("| ") and "---" not in line][1:]
    tabled = [r for r in loaded.values() if r["task"] in PUBLISHED or r["task"] in PUBLISHED_SUCCESS]
    assert len(rows) == len(tabled) > 0
    hopper = next(line for line in rows if line.startswith("| hopper | our expert |"))
    random = report.load_reference(results, "hopper")["return_mean"]
    paper = [(PUBLISHED["hopper"][m][0] - random) / (PUBLISHED["hopper"]["expert"] - random) for m in ("bc", "noisebc", "ccil")]
    ours = report.normalised_scores(loaded["hopper"], report.load_reference(results, "hopper"))
    assert f"| {paper[0]:.2f} / {paper[1]:.2f} / {paper[2]:.2f} |" in hopper
    assert f"| {ours['bc']:.2f} / {ours['noisebc']:.2f} / {ours['ccil']:.2f} |" in hopper
    assert f"| {paper[2] - paper[0]:+.2f} |" in hopper
    comparison = loaded["hopper"]["comparisons"]["ccil_vs_bc"]
    assert f"({comparison['wins']}/{comparison['seeds']}, p = {comparison['p_value']:.2f}) |" in hopper


def test_the_paper_against_ours_names_each_rows_selection_record_or_says_it_predates_the_protocol(workspace):
    from ccil_rl.report.paper_vs_ours import paper_vs_ours_table

    results, _ = workspace
    loaded = report.load_results(results)
    loaded["hopper"]["protocol"] = {"record": "results/selection/hopper.json", "overridden": None}
    loaded["halfcheetah"].pop("protocol", None)
    rows = {line.split(" | ")[0] + " | " + line.split(" | ")[1]: line for line in paper_vs_ours_table(loaded, results)
            if line.startswith("| ")}
    assert rows["| hopper | our expert"].endswith("| `results/selection/hopper.json` |")
    assert rows["| halfcheetah | our expert"].endswith("| before the protocol |")


def test_each_selection_axis_gets_a_row_with_its_winner_in_bold_its_success_rate_if_recorded_and_a_misfit_named(
        tmp_path):
    from ccil_rl.report.choices import choices_table

    (tmp_path / "selection").mkdir()
    axis = {"axis": "labels", "judge": "ccil", "winner": 1, "candidates": [
        {"option": [], "mean": -0.918}, {"option": ["labels.solver=newton"], "mean": -0.8, "success_rate": 0.873},
        {"option": ["labels=disturbed_action"], "mean": None, "does_not_fit": "labels.max_transitions: ..."}]}
    (tmp_path / "selection" / "drone_hover.json").write_text(json.dumps(
        {"protocol": {"axes": [axis], "development_seeds": [0, 1, 2, 3, 4]}}))
    (tmp_path / "selection" / "metaworld_push.json").write_text(json.dumps({"dynamics": {}}))  # no protocol: no row
    header, _, row, _, note = choices_table(tmp_path)
    assert row == ("| drone_hover | labels (ccil) | (as configured): -0.918; **labels.solver=newton: -0.8 (87% "
                   "success)**; "
                   "labels=disturbed_action: does not fit in memory |")
    assert note.startswith("Development seeds 0, 1, 2, 3, 4")
    assert choices_table(tmp_path / "none") == []


def test_a_row_of_returns_near_one_shows_three_significant_figures_and_a_row_in_the_thousands_whole_numbers():
    from ccil_rl.report.summary import return_decimals

    row = lambda expert, *means: {"expert": {"return_mean": expert}, "methods": {f"m{i}": {"return_mean": m}
                                                                               for i, m in enumerate(means)}}
    assert return_decimals(row(-0.749, -0.779, -0.880)) == 3  # drone_hover: -0.880, not "-1"
    assert return_decimals(row(-12.0, -10349.0)) == 0  # the largest return sets the scale
    assert return_decimals(row(None, 45.0, 12.0)) == 1
    assert return_decimals(row(3694.0, 3440.0)) == 0 and return_decimals(row(None, 0.0)) == 0
