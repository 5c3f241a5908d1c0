"""Dynamics-model selection by the theorems' bounds: formulas, the candidate grid, the choice, the record."""
from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf

from ccil_rl.config import DynamicsConfig
from ccil_rl.data.demos import collect_demonstrations, split_episodes
from ccil_rl.run.stages import train_dynamics
from ccil_rl.selection import candidate_configs, error_bound, select_dynamics
from ccil_rl.tasks import get_task


def dynamics_cfg(**selection):
    cfg = OmegaConf.structured(DynamicsConfig)
    cfg.selection.update(selection)
    return cfg


def test_bounds_follow_the_theorems():
    assert error_bound("backtrack", 0.1, 3.0, 0.5) == pytest.approx(0.1 + 2 * 3.0 * 0.5)
    assert error_bound("disturbed_action", 0.1, 3.0, 0.5) == pytest.approx(0.001 * 3.0 + 4.0 * 0.1)
    with pytest.raises(ValueError):
        error_bound("other", 0.1, 1.0, 1.0)


def test_default_grid_is_the_appendix_sweep_plus_the_unconstrained_reference():
    candidates = candidate_configs(dynamics_cfg(mode="bound"))
    assert len(candidates) == 25
    assert candidates[0][1].continuity == {"name": "none"}
    grid = {(p["lipschitz"], p["penalty_weight"], p["sampling_sigma"]) for p, _ in candidates[1:]}
    assert len(grid) == 24 and (10.0, 0.5, 5e-4) in grid and (2.0, 0.3, 1e-4) in grid
    assert all(c.continuity.name == "sampling" and "selection" not in c for _, c in candidates[1:])
    # the candidates' node holds what their description says, with the sampling penalty's other defaults
    params, cfg = candidates[1]
    assert cfg.continuity == {"name": "sampling", "lipschitz": params["lipschitz"], "weight": params["penalty_weight"],
                              "sigma": params["sampling_sigma"], "num_samples": 1, "fraction": 1.0}


def test_candidates_keep_the_configured_sampling_penaltys_other_settings():
    dcfg = dynamics_cfg(mode="bound", lipschitz=[3.0], penalty_weight=[0.5], sampling_sigma=[1e-4])
    dcfg.continuity = {"name": "sampling", "lipschitz": 9.0, "weight": 9.0, "sigma": 9.0, "num_samples": 5, "fraction": 0.5}
    (none, _), (params, cfg) = candidate_configs(dcfg)
    assert params == {"continuity": "sampling", "lipschitz": 3.0, "penalty_weight": 0.5, "sampling_sigma": 1e-4}
    assert cfg.continuity == {"name": "sampling", "lipschitz": 3.0, "weight": 0.5, "sigma": 1e-4, "num_samples": 5,
                              "fraction": 0.5}


@pytest.fixture(scope="module")
def pendulum_split():
    task = get_task("pendulum_cont")
    demos = collect_demonstrations(task.make_env(6, 0), task.make_expert(), 6, 100)
    return split_episodes(demos, 0.34, 0)


def test_the_smallest_bound_is_chosen_and_recorded(pendulum_split):
    train, validation = pendulum_split
    dcfg = dynamics_cfg(mode="bound", lipschitz=[2.0, 10.0], penalty_weight=[0.5], sampling_sigma=[3e-4])
    dcfg.hidden = [32, 32]

    def fit(candidate, index):
        return train_dynamics(train, validation, candidate, seed=0, max_steps=30, progress=False)

    model, figures, record = select_dynamics(train, validation, dcfg, "backtrack", fit)
    bounds = [c["bound"] for c in record["candidates"]]
    assert len(bounds) == 3 and record["chosen"] == bounds.index(min(bounds))
    assert [c["chosen"] for c in record["candidates"]].count(True) == 1
    chosen = record["candidates"][record["chosen"]]
    assert figures is chosen["figures"]
    c_norm = float((train["next", "observation"] - train["observation"]).mean(0).norm())
    assert record["c_norm"] == pytest.approx(c_norm)
    for cand in record["candidates"]:
        assert cand["bound"] == pytest.approx(cand["validation_error"] + 2 * cand["lipschitz_measured"] * c_norm)
    assert record["candidates"][1]["lipschitz_target"] == 4.0
    pred = model(train["observation"][:5], train["action"][:5])
    assert torch.isfinite(pred).all()


def run_selection(tmp_path, *overrides: str) -> dict:
    """A smoke CCIL run with dynamics=bound_selection and a one-λ grid; ``overrides`` complete it."""
    from hydra import compose, initialize_config_dir

    from ccil_rl.config import register_configs
    from ccil_rl.run import run
    from conftest import REPO_ROOT

    register_configs()
    with initialize_config_dir(config_dir=str(REPO_ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[
            "budget=smoke", "seeds=[0]", "methods=[ccil]", "dynamics=bound_selection", "progress=false",
            "logger.backend=none", "budget.eval_episodes=2", "dynamics.selection.lipschitz=[2.0]",
            "dynamics.selection.penalty_weight=[0.5]", *overrides])
    return run(cfg, tmp_path)


def test_results_json_of_a_bound_selected_run_holds_the_selection(tmp_path):
    results = run_selection(tmp_path, "dynamics.selection.sampling_sigma=[1e-4,5e-4]", "dynamics.selection.max_steps=20")
    (selection,) = results["dynamics_selection"]
    assert selection["seed"] == 0 and len(selection["candidates"]) == 3
    assert selection["criterion"] == "0.001 L + (1 + L) eps"
    assert all(c["figures"]["optim_steps"] == 20 for c in selection["candidates"])
    assert results["dynamics"][0] == selection["candidates"][selection["chosen"]]["figures"]


def test_retrain_trains_the_chosen_candidate_again_with_the_budgets_steps(tmp_path):
    results = run_selection(tmp_path, "dynamics.selection.sampling_sigma=[1e-4]", "dynamics.selection.max_steps=5",
                            "dynamics.selection.retrain=true")
    (selection,) = results["dynamics_selection"]
    assert selection["retrained"] is True
    assert all(c["figures"]["optim_steps"] == 5 for c in selection["candidates"])
    final = results["dynamics"][0]
    chosen = selection["candidates"][selection["chosen"]]
    assert final["optim_steps"] > 5
    assert final["continuity"] == chosen["continuity"]


@pytest.mark.parametrize("task", ["metaworld_push", "metaworld_soccer", "metaworld_drawer_open", "metaworld_window_close"])
def test_task_configs_without_release_settings_use_the_recorded_choice(task):
    """The four MetaWorld tasks the release has no settings for fix the model scripts/choose_dynamics.py chose."""
    import json

    from hydra import compose, initialize_config_dir

    from ccil_rl.config import register_configs
    from conftest import REPO_ROOT

    from ccil_rl.objectives.continuity import FLAT_FIELDS

    # recorded with the flat names (continuity, lipschitz, penalty_weight, sampling_sigma)
    chosen = json.loads((REPO_ROOT / "results" / "selection" / f"{task}.json").read_text())["chosen"]
    register_configs()
    with initialize_config_dir(config_dir=str(REPO_ROOT / "conf"), version_base="1.3"):
        node = compose("config", overrides=[f"task={task}"]).dynamics.continuity
    setting = {flat: name for name, flat in FLAT_FIELDS.items()}
    assert {key: node.name if key == "continuity" else node[setting[key]] for key in chosen} == pytest.approx(chosen)
