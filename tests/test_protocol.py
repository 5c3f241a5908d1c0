"""The selection protocol (docs/protocol.md): held-out runs use the recorded settings or stop; selection decides
each axis on development seeds and records every candidate."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from ccil_rl.artifacts import write_json
from ccil_rl.config import validate_config
from ccil_rl.errors import ConfigError
from ccil_rl.protocol import check_protocol, record_path, result_settings
from ccil_rl.protocol.record import DEFAULT_RECORDS, recorded_settings
from ccil_rl.protocol.select import compose_config, select

from conftest import REPO_ROOT

HELD_OUT = ["task=pendulum_cont", "budget=paper", "seeds=[100]"]


def write_record(folder: Path, *overrides: str) -> Path:
    """A record whose settings are those of ``overrides`` (as a selection that chose them would write)."""
    cfg = compose_config([*overrides, f"protocol.records={folder}"])
    path = record_path(cfg)
    write_json(path, {"protocol": {"settings": result_settings(cfg), "chosen_overrides": []}})
    return path


def test_a_held_out_run_without_a_record_stops_and_says_how_to_choose(tmp_path):
    cfg = compose_config([*HELD_OUT, f"protocol.records={tmp_path}"])
    with pytest.raises(ConfigError, match=r"^protocol: no selection record for pendulum_cont .*"
                                          r"python -m ccil_rl.protocol.select task=pendulum_cont.*allow_override"):
        check_protocol(cfg)


def test_a_held_out_run_that_differs_from_the_record_names_the_field_and_the_override(tmp_path):
    write_record(tmp_path, *HELD_OUT)
    cfg = compose_config([*HELD_OUT, f"protocol.records={tmp_path}", "policy.lr=0.5"])
    with pytest.raises(ConfigError, match=r"^policy\.lr: 0\.5 here but 0\.001 in the recorded choice .*"
                                          r"protocol\.allow_override=true") as err:
        check_protocol(cfg)
    assert "\n" not in str(err.value)


def test_the_recorded_settings_run_and_are_marked_with_their_record(tmp_path):
    path = write_record(tmp_path, *HELD_OUT)
    mark = check_protocol(compose_config([*HELD_OUT, f"protocol.records={tmp_path}"]))
    assert mark == {"record": str(path), "overridden": None}


def test_a_recorded_continuity_with_settings_its_option_does_not_read_matches_the_validated_run(tmp_path):
    """A task's YAML may keep another option's settings in dynamics.continuity (the sampling penalty beside the
    slack's cost): the selection records them as composed, the run drops them in validate_config before the guard."""
    extra = ["dynamics/continuity=sampling", "+dynamics.continuity.cost=1.0"]
    path = write_record(tmp_path, *HELD_OUT, *extra)
    cfg = compose_config([*HELD_OUT, *extra, f"protocol.records={tmp_path}"])
    validate_config(cfg)
    assert "cost" not in cfg.dynamics.continuity
    assert check_protocol(cfg) == {"record": str(path), "overridden": None}
    other = compose_config([*HELD_OUT, *extra, "dynamics.continuity.lipschitz=3.0", f"protocol.records={tmp_path}"])
    validate_config(other)
    with pytest.raises(ConfigError, match=r"^dynamics\.continuity\.lipschitz: 3\.0 here but "):
        check_protocol(other)


def test_an_allowed_override_runs_and_lists_the_differing_fields(tmp_path):
    write_record(tmp_path, *HELD_OUT)
    cfg = compose_config([*HELD_OUT, f"protocol.records={tmp_path}", "policy.lr=0.5", "noisebc.sigma=0.2",
                          "protocol.allow_override=true"])
    assert check_protocol(cfg)["overridden"] == ["noisebc.sigma", "policy.lr"]


def test_what_a_run_measures_may_differ_from_the_selection(tmp_path):
    write_record(tmp_path, *HELD_OUT)
    cfg = compose_config([*HELD_OUT, f"protocol.records={tmp_path}", "seeds=[100,101]", "budget.eval_episodes=7",
                          "robustness.enabled=true", "eval.seed_offset=20000", "progress=false", "threads=1"])
    assert check_protocol(cfg)["overridden"] is None


def test_a_field_added_after_the_record_agrees_at_the_value_that_reproduces_the_earlier_behaviour(tmp_path):
    path = write_record(tmp_path, *HELD_OUT)
    document = json.loads(path.read_text())
    del document["protocol"]["settings"]["labels.max_transitions"]  # as a record written before the field existed
    write_json(path, document)
    assert check_protocol(compose_config([*HELD_OUT, f"protocol.records={tmp_path}"]))["overridden"] is None
    with pytest.raises(ConfigError, match=r"^labels\.max_transitions: 1000 here but None in the recorded choice"):
        check_protocol(compose_config([*HELD_OUT, f"protocol.records={tmp_path}", "labels.max_transitions=1000"]))


@pytest.mark.parametrize("overrides", [
    ["task=pendulum_cont", "budget=paper", "seeds=[0,1]"],  # development seeds
    ["task=pendulum_cont", "budget=default", "seeds=[100]"],  # not the published budget
    ["task=pendulum_cont", "budget=smoke"],
    ["task=gym", "task.env_id=Pendulum-v1", "budget=paper", "seeds=[100]"],  # a user's own env
])
def test_development_runs_are_never_stopped(tmp_path, overrides):
    assert check_protocol(compose_config([*overrides, f"protocol.records={tmp_path}", "policy.lr=0.5"])) is None


def test_the_cli_refuses_a_held_out_run_before_anything_trains(tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "ccil_rl", *HELD_OUT, f"protocol.records={tmp_path}",
                           f"hydra.run.dir={run_dir}"], cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("error: protocol: no selection record for pendulum_cont")
    assert not (run_dir / "seeds").exists() and not (run_dir / "cache").exists()


def _canned(returns: dict[tuple[str, float], list[float]], seen: list):
    """A stand-in for the pipeline that returns ``returns[(judge, noisebc.sigma)]`` and records the configs."""
    def execute(cfg, run_dir):
        seen.append(cfg)
        (judge,) = cfg.methods
        per_seed = returns.get((judge, cfg.noisebc.sigma), [0.0] * len(cfg.seeds))
        success = 0.5 if judge == "bc" else None  # a task with a success signal, seen through BC's runs only
        return {"methods": {judge: {"per_seed": [{"return_mean": r} for r in per_seed], "success_rate": success}}}
    return execute


def test_selection_keeps_the_best_development_return_and_fixes_it_for_later_axes(tmp_path):
    axes = ("protocol.candidates=[{name:noise,judge:noisebc,options:[['noisebc.sigma=0.1'],['noisebc.sigma=0.2']]},"
            "{name:policy,judge:bc,options:[['policy=release'],['policy=mlp64']]}]")
    seen: list = []
    returns = {("noisebc", 0.1): [1.0, 2.0, 3.0], ("noisebc", 0.2): [4.0, 2.0, 3.0], ("bc", 0.2): [5.0, 5.0, 5.0]}
    record = select(["task=pendulum_cont", "budget=smoke", axes], tmp_path, say=lambda m: None,
                    execute=_canned(returns, seen))
    noise, policy = record["axes"]
    assert [c["mean"] for c in noise["candidates"]] == [2.0, 3.0] and noise["winner"] == 1
    assert policy["winner"] == 0  # a tie keeps the first listed
    assert [c["success_rate"] for c in noise["candidates"]] == [None, None]
    assert [c["success_rate"] for c in policy["candidates"]] == [0.5, 0.5]
    assert record["chosen_overrides"] == ["noisebc.sigma=0.2", "policy=release"]
    assert record["settings"]["noisebc.sigma"] == 0.2
    # every run is a development run of the judge alone, later axes with the earlier winners
    assert all(list(c.seeds) == [0, 1, 2, 3, 4] and c.eval.seed_offset == 50000 for c in seen)
    assert all(not c.robustness.enabled and c.budget.validation_episodes == 0 for c in seen)  # figures nothing reads
    assert [list(c.methods) for c in seen] == [["noisebc"]] * 2 + [["bc"]] * 2
    assert [c.noisebc.sigma for c in seen[2:]] == [0.2, 0.2]
    assert len({c.shared_cache for c in seen}) == 1


def test_a_candidate_that_composes_to_an_earlier_one_is_not_run_again(tmp_path):
    axes = "protocol.candidates=[{name:labels,judge:ccil,options:[[],['labels=backtrack'],['labels=disturbed_action']]}]"
    seen: list = []
    record = select(["task=pendulum_cont", "budget=smoke", axes], tmp_path, say=lambda m: None,
                    execute=_canned({}, seen))
    (labels,) = record["axes"]
    assert len(seen) == 2  # pendulum_cont's own labels are one of the two modes
    assert len(labels["candidates"]) == 3 and sum(c.get("same_as") is not None for c in labels["candidates"]) == 1


def test_a_labels_candidate_records_how_many_labels_each_development_seed_generated_and_kept(tmp_path):
    axes = ("protocol.candidates=[{name:labels,judge:ccil,options:[[],['labels.max_distance=0.5']]},"
            "{name:noisebc,judge:noisebc,options:[[]]}]")

    def execute(cfg, run_dir):
        (judge,) = cfg.methods
        results = {"methods": {judge: {"per_seed": [{"return_mean": 1.0}] * len(cfg.seeds)}}}
        if judge == "ccil":  # a tighter ε keeps fewer labels
            kept = 3 if cfg.labels.max_distance == 0.5 else 7
            results["labels"] = {"per_seed": [{"generated": 10, "accepted": kept + seed} for seed in cfg.seeds]}
        return results

    said: list[str] = []
    labels, noisebc = select(["task=pendulum_cont", "budget=smoke", axes], tmp_path, say=said.append,
                             execute=execute)["axes"]
    assert [c["labels"] for c in labels["candidates"]] == [
        {"generated": [10] * 5, "accepted": [7, 8, 9, 10, 11]}, {"generated": [10] * 5, "accepted": [3, 4, 5, 6, 7]}]
    assert noisebc["candidates"][0]["labels"] is None  # NoiseBC trains on no labels
    assert any("labels kept [3, 4, 5, 6, 7]" in line for line in said)


def test_an_option_that_composes_to_an_earlier_axis_winner_reuses_its_run(tmp_path):
    axes = ("protocol.candidates=[{name:policy,judge:bc,options:[['policy=release'],['policy=mlp64']]},"
            "{name:scaler,judge:bc,options:[[],['policy.obs_std_eps=1e-3']]},"
            "{name:noisebc,judge:noisebc,options:[[]]}]")
    seen: list = []
    record = select(["task=pendulum_cont", "budget=smoke", axes], tmp_path, say=lambda m: None,
                    execute=_canned({}, seen))
    policy, scaler, noisebc = record["axes"]
    assert len(seen) == 4  # the scaler's first option is the policy axis' winner; NoiseBC is another judge
    assert scaler["candidates"][0]["same_as"] == "policy/0"
    assert scaler["candidates"][0]["per_seed"] == policy["candidates"][0]["per_seed"]
    assert noisebc["candidates"][0]["same_as"] is None


def test_an_option_this_machine_cannot_hold_is_recorded_with_its_reason_and_never_wins(tmp_path):
    from ccil_rl.errors import DoesNotFitError

    axes = "protocol.candidates=[{name:noise,judge:noisebc,options:[['noisebc.sigma=0.1'],['noisebc.sigma=0.2']]}]"
    canned = _canned({("noisebc", 0.1): [1.0, 1.0, 1.0]}, [])

    def execute(cfg, run_dir):
        if cfg.noisebc.sigma == 0.2:
            raise DoesNotFitError("labels.max_transitions: 48.0 M labels need about 54.2 GiB")
        return canned(cfg, run_dir)
    (noise,) = select(["task=pendulum_cont", "budget=smoke", axes], tmp_path, say=lambda m: None,
                      execute=execute)["axes"]
    assert noise["winner"] == 0
    assert noise["candidates"][1]["mean"] is None and "54.2 GiB" in noise["candidates"][1]["does_not_fit"]


def test_a_selection_run_again_reuses_its_kept_finished_runs_and_reruns_any_that_differ(tmp_path):
    axes = "protocol.candidates=[{name:noise,judge:noisebc,options:[['noisebc.sigma=0.1'],['noisebc.sigma=0.2']]}]"
    overrides = ["task=pendulum_cont", "budget=smoke", axes]

    def execute(cfg, run_dir):
        seen.append(cfg.noisebc.sigma)
        return {"config": OmegaConf.to_container(cfg, resolve=True),
                "methods": {"noisebc": {"per_seed": [{"return_mean": cfg.noisebc.sigma}] * len(cfg.seeds)}}}
    kept = tmp_path / "kept"
    seen: list = []
    first = select(overrides, tmp_path / "runs", say=lambda m: None, execute=execute, finished=kept)
    assert seen == [0.1, 0.2] and sorted(p.name for p in kept.iterdir()) == ["noise-0.json", "noise-1.json"]
    seen.clear()  # the run folders are lost; the kept copies are not
    said: list = []
    again = select(overrides, tmp_path / "elsewhere", say=said.append, execute=execute, finished=kept)
    assert seen == [] and again["axes"] == first["axes"]
    assert sum(m.endswith("from its kept run") for m in said) == 2
    seen.clear()  # one kept run is of other settings: that one runs again
    (kept / "noise-1.json").write_text((kept / "noise-0.json").read_text())
    select(overrides, tmp_path / "runs", say=lambda m: None, execute=execute, finished=kept)
    assert seen == [0.2]


def test_a_selection_prepares_every_option_of_an_axis_before_it_waits_for_any_and_keeps_what_finished(tmp_path):
    """Two selection jobs on one run folder spread over an axis' options: each option is prepared (its free seeds
    computed, None while another job holds one) before any is waited for; a prepared option that finished is kept
    and not run again, and one made before is not prepared."""
    axes = ("protocol.candidates=[{name:noise,judge:noisebc,options:[['noisebc.sigma=0.1'],['noisebc.sigma=0.2'],"
            "['noisebc.sigma=0.1']]}]")
    events: list = []

    def results(cfg):
        return {"config": OmegaConf.to_container(cfg, resolve=True),
                "methods": {"noisebc": {"per_seed": [{"return_mean": cfg.noisebc.sigma}] * len(cfg.seeds)}}}

    def prepare(cfg, run_dir):
        events.append(("prepare", cfg.noisebc.sigma))
        return None if cfg.noisebc.sigma == 0.1 else results(cfg)  # another job still holds a seed of 0.1

    def execute(cfg, run_dir):
        events.append(("execute", cfg.noisebc.sigma))
        return results(cfg)
    kept = tmp_path / "kept"
    (noise,) = select(["task=pendulum_cont", "budget=smoke", axes], tmp_path / "runs", say=lambda m: None,
                      execute=execute, finished=kept, prepare=prepare)["axes"]
    assert events == [("prepare", 0.1), ("prepare", 0.2), ("execute", 0.1)]
    assert noise["winner"] == 1 and noise["candidates"][2]["same_as"] == "noise/0"
    assert sorted(p.name for p in kept.iterdir()) == ["noise-0.json", "noise-1.json"]


def test_a_selection_at_a_budget_no_held_out_run_uses_stops_before_anything_runs(tmp_path, capsys):
    from ccil_rl.protocol.select import main

    assert main(["task=pendulum_cont", "budget=default", "--runs", str(tmp_path)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("error: budget=default:") and "budget=paper" in line and "protocol.records=DIR" in line
    assert not any(tmp_path.iterdir())


def test_a_real_selection_writes_a_record_that_the_held_out_guard_accepts(tmp_path):
    axes = "protocol.candidates=[{name:noise,judge:noisebc,options:[['noisebc.sigma=0.01'],['noisebc.sigma=0.1']]}]"
    records = tmp_path / "records"
    proc = subprocess.run(
        [sys.executable, "-m", "ccil_rl.protocol.select", "task=pendulum_cont", "budget=smoke", axes,
         "protocol.development_seeds=[0,1]", "budget.eval_episodes=2", "budget.max_policy_steps=5",
         "progress=false", "logger.backend=none", "threads=1", f"protocol.records={records}",
         "--runs", str(tmp_path / "runs")], cwd=REPO_ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    record = json.loads((records / "pendulum_cont.json").read_text())["protocol"]
    (noise,) = record["axes"]
    assert [len(c["per_seed"]) for c in noise["candidates"]] == [2, 2]
    assert noise["winner"] == max(range(2), key=lambda i: (noise["candidates"][i]["mean"], -i))
    chosen = noise["candidates"][noise["winner"]]["option"]
    held_out = compose_config(["task=pendulum_cont", "budget=smoke", "budget.eval_episodes=2",
                               "budget.max_policy_steps=5", *chosen, f"protocol.records={records}"])
    assert result_settings(held_out) == record["settings"]
    assert not (records / "in-progress" / "pendulum_cont").exists()  # the kept runs went with the record


@pytest.mark.parametrize("path", sorted(DEFAULT_RECORDS.glob("*.json")), ids=lambda p: p.stem)
def test_each_task_config_holds_the_settings_its_record_chose(path):
    record = json.loads(path.read_text()).get("protocol")
    if record is None:
        pytest.skip(f"{path.name} holds no protocol selection (a dynamics choice only)")
    cfg = compose_config(record["overrides"])
    assert result_settings(cfg) == recorded_settings(record), \
        f"conf/task/{cfg.task.name}.yaml (or conf/task_data/ for another data source) does not hold the winners "\
        f"{record['chosen_overrides']} of {path.name}"


def test_a_selection_for_another_data_source_applies_to_that_source_only():
    """hopper's winners on the paper's data (conf/task_data/hopper_d4rl_paper.yaml: Newton's exact root) leave
    hopper on our expert's data with its own record's (conf/task/hopper.yaml: Broyden's)."""
    paper, ours = compose_config(["task=hopper", "data=d4rl_paper"]), compose_config(["task=hopper"])
    assert (paper.noisebc.sigma, paper.labels.solver) == (0.003, "newton")
    assert (ours.noisebc.sigma, ours.labels.solver) == (0.003, "broyden")


def test_walker2d_on_the_papers_data_composes_the_policy_class_its_record_chose_as_the_group_option_sets_it():
    """conf/task_data/walker2d_d4rl_paper.yaml writes out conf/policy/mlp64.yaml's fields (an interpolated config
    cannot override a group); they must stay what choosing the option gives, and leave walker2d on our data alone."""
    paper = compose_config(["task=walker2d", "data=d4rl_paper"])
    chosen = compose_config(["task=walker2d", "data=d4rl_paper", "policy=mlp64"])
    assert paper.policy == chosen.policy and paper.policy.hidden == [64, 64]
    assert compose_config(["task=walker2d"]).policy.name == "release"


def test_runs_sharing_a_cache_train_each_dynamics_model_and_evaluate_the_expert_once_with_the_same_figures(tmp_path):
    """Two label settings over one shared cache: one dynamics model and one evaluation of the expert per seed between
    them, and each run's figures equal to the same run with its own cache."""
    from ccil_rl.run import run

    tiny = ["task=pendulum_cont", "budget=smoke", "seeds=[0]", "methods=[ccil]", "budget.eval_episodes=2",
            "budget.max_policy_steps=5", "progress=false", "logger.backend=none", "threads=1"]
    shared = f"shared_cache={tmp_path / 'shared'}"
    alone = run(compose_config([*tiny, "labels.max_distance=0.5"]), tmp_path / "alone")
    first = run(compose_config([*tiny, shared]), tmp_path / "first")
    second = run(compose_config([*tiny, shared, "labels.max_distance=0.5"]), tmp_path / "second")
    assert len(list((tmp_path / "shared").glob("dynamics-*/seed0"))) == 1
    assert len(list((tmp_path / "shared").glob("expert-*/seed0/expert_evaluation.json"))) == 1
    assert second["dynamics"] == first["dynamics"] == alone["dynamics"]
    assert second["expert"] == first["expert"] == alone["expert"] is not None
    assert second["methods"] == alone["methods"] and second["labels"] == alone["labels"]


def test_the_label_type_shares_a_fixed_dynamics_model_and_keys_a_bound_selection(tmp_path):
    import torch
    from tensordict import TensorDict

    from ccil_rl.run.cache import SeedCache, dynamics_store

    def folder(*overrides):
        cfg = compose_config(["task=pendulum_cont", "budget=smoke", f"shared_cache={tmp_path}", *overrides])
        return dynamics_store(cfg, demos, 0, SeedCache(None)).directory

    demos = TensorDict({"observation": torch.zeros(4, 3), "action": torch.zeros(4, 1), "episode": torch.zeros(4),
                        ("next", "observation"): torch.zeros(4, 3)}, batch_size=[4])
    assert folder("labels=backtrack") == folder("labels=disturbed_action")
    assert folder("dynamics=bound_selection", "labels=backtrack") != folder("dynamics=bound_selection",
                                                                            "labels=disturbed_action")


@pytest.mark.parametrize("task, dynamics_axis", [("drone_hover", []), ("drone_circle", ["dynamics", "dynamics_scaler"]),
                                                 ("drone_flythrough", ["dynamics", "dynamics_scaler"])])
def test_a_task_config_can_declare_its_own_candidate_set(task, dynamics_axis):
    from ccil_rl.protocol import axes_from_config

    axes = axes_from_config(compose_config([f"task={task}"]).protocol.candidates)
    assert [a.name for a in axes] == ["demonstrations", "policy", "scaler", "noisebc", *dynamics_axis, "labels"]
    assert [a.name for a in axes_from_config(compose_config(["task=hopper"]).protocol.candidates)] == \
        ["policy", "noisebc", "labels"]


def test_the_selection_names_the_config_file_that_fixes_its_winners_for_each_data_source(repo_root):
    from ccil_rl.protocol.select import winners_config

    expert = winners_config(compose_config(["task=hopper"]))
    paper = winners_config(compose_config(["task=hopper", "data=d4rl_paper"]))
    assert (expert, paper) == ("conf/task/hopper.yaml", "conf/task_data/hopper_d4rl_paper.yaml")
    assert (repo_root / expert).is_file() and (repo_root / paper).is_file()


def test_the_drone_paths_dynamics_candidate_trains_the_sampling_penalty_without_a_slack():
    from ccil_rl.objectives.continuity import SamplingPenalty, make_continuity
    from ccil_rl.protocol import axes_from_config

    base = compose_config(["task=drone_circle"])
    (axis,) = [a for a in axes_from_config(base.protocol.candidates) if a.name == "dynamics"]
    options = [make_continuity(compose_config(["task=drone_circle", *o]).dynamics.continuity) for o in axis.options]
    assert type(options[0]).__name__ == "Slack" and options[0].cost == 1.0
    assert options[1] == SamplingPenalty(lipschitz=2.0, weight=0.5, sigma=3e-4, num_samples=1, fraction=1.0)
