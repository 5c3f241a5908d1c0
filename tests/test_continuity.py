"""The continuity options: one class, one YAML file and one registry line each (ccil_rl.objectives.continuity)."""
from __future__ import annotations

import json
import shutil
from dataclasses import dataclass

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from ccil_rl.config import DynamicsConfig, config_from_record, register_configs, validate_config
from ccil_rl.errors import ConfigError
from ccil_rl.objectives.continuity import (
    CONTINUITY,
    Continuity,
    FitBatch,
    JacobianPenalty,
    NoContinuity,
    SamplingPenalty,
    Slack,
    SpectralCap,
    check,
    continuity_node,
    make_continuity,
)
from ccil_rl.run.stages import train_dynamics

from conftest import REPO_ROOT, make_transitions


def compose_cfg(*overrides: str, conf=REPO_ROOT / "conf"):
    register_configs()
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def _numeric_settings(node: dict, path: str = "dynamics.continuity"):
    """``(path, keys)`` of every numeric setting of an option node, nested options included."""
    for key, value in node.items():
        if isinstance(value, dict):
            yield from ((p, [key, *k]) for p, k in _numeric_settings(value, f"{path}.{key}"))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            yield f"{path}.{key}", [key]


def _set(node: dict, keys: list[str], value) -> dict:
    node = json.loads(json.dumps(node))
    inner = node
    for key in keys[:-1]:
        inner = inner[key]
    inner[keys[-1]] = value
    return node


@pytest.mark.parametrize("name", list(CONTINUITY))
def test_every_registered_option_builds_from_its_yaml(name):
    assert (REPO_ROOT / "conf" / "dynamics" / "continuity" / f"{name}.yaml").exists()
    cfg = compose_cfg(f"dynamics/continuity={name}")
    option = make_continuity(cfg.dynamics.continuity)
    assert type(option) is CONTINUITY[name]
    validate_config(cfg)  # what a run records: the option's name and fields, nothing else
    assert OmegaConf.to_container(cfg.dynamics.continuity) == continuity_node(option)
    assert make_continuity(continuity_node(option)) == option
    # the dynamics=<name> shorthand of the command line picks the same option
    assert make_continuity(compose_cfg(f"dynamics={name}").dynamics.continuity) == option


def test_the_yamls_set_only_what_differs_from_the_class_defaults():
    assert make_continuity(compose_cfg("dynamics=jacobian").dynamics.continuity) == JacobianPenalty(
        power_iterations=1, fraction=0.25)
    for name in ("none", "spectral", "sampling", "slack"):
        assert make_continuity({"name": name}) == CONTINUITY[name]()


@pytest.mark.parametrize("name", list(CONTINUITY))
def test_every_option_validates_its_own_fields_with_a_one_line_error_naming_the_field_path(name):
    node = continuity_node(CONTINUITY[name]())
    for path, keys in _numeric_settings(node):
        with pytest.raises(ConfigError) as err:
            make_continuity(_set(node, keys, -1))
        message = str(err.value)
        assert message.startswith(f"{path}: expected ") and message.endswith(("got -1.0", "got -1")), message
        assert "\n" not in message
        with pytest.raises(ConfigError, match=rf"^{path.replace('.', '[.]')}: expected (a number|an integer), got 'abc'$"):
            make_continuity(_set(node, keys, "abc"))
    with pytest.raises(ConfigError, match=r"^dynamics\.continuity\.cpa: not a setting of any continuity option"):
        make_continuity({**node, "cpa": 1.0})


def test_validate_config_names_the_full_field_path_on_the_command_line():
    cfg = compose_cfg("dynamics=spectral", "dynamics.continuity.cap=-1")
    with pytest.raises(ConfigError, match=r"^dynamics\.continuity\.cap: expected a positive number, got -1\.0$"):
        validate_config(cfg)
    cfg = compose_cfg("dynamics=slack", "dynamics.continuity.penalty.fraction=0")
    with pytest.raises(ConfigError, match=r"^dynamics\.continuity\.penalty\.fraction: expected a value in \(0, 1\]"):
        validate_config(cfg)


def test_a_tasks_settings_for_its_own_option_give_way_to_the_option_chosen_on_the_command_line():
    cfg = compose_cfg("task=drone_hover", "dynamics=spectral", "dynamics.continuity.cap=1.5")
    assert "cost" in cfg.dynamics.continuity  # the task's slack settings, merged by Hydra
    validate_config(cfg)
    assert OmegaConf.to_container(cfg.dynamics.continuity) == {"name": "spectral", "cap": 1.5}
    # the task's own option gets them
    cfg = compose_cfg("task=drone_hover")
    assert make_continuity(cfg.dynamics.continuity) == Slack(cost=1.0, penalty=SamplingPenalty(lipschitz=2.0, weight=0.5))
    # switching the slack's penalty keeps the settings the two penalties share
    cfg = compose_cfg("task=drone_hover", "dynamics.continuity.penalty.name=jacobian")
    assert make_continuity(cfg.dynamics.continuity) == Slack(cost=1.0, penalty=JacobianPenalty(lipschitz=2.0, weight=0.5))


def test_configs_recorded_with_flat_fields_are_read_into_the_node_layout():
    flat = {"lipschitz": 3.0, "penalty_weight": 0.5, "sampling_sigma": 1e-4, "num_samples": 5, "power_iterations": 1,
            "penalty_fraction": 0.5, "spectral_cap": 4.0, "slack_cost": 1.0, "slack_penalty": "jacobian",
            "hidden": [64], "epochs": 3}
    expected = {
        "none": NoContinuity(),
        "spectral": SpectralCap(4.0),
        "sampling": SamplingPenalty(lipschitz=3.0, weight=0.5, sigma=1e-4, num_samples=5, fraction=0.5),
        "jacobian": JacobianPenalty(lipschitz=3.0, weight=0.5, power_iterations=1, fraction=0.5),
        "slack": Slack(cost=1.0, penalty=JacobianPenalty(lipschitz=3.0, weight=0.5, power_iterations=1, fraction=0.5)),
    }
    for name, option in expected.items():
        cfg = config_from_record({"task": {"name": "pendulum_cont"}, "dynamics": {**flat, "continuity": name}})
        assert OmegaConf.to_container(cfg.dynamics.continuity) == continuity_node(option)
        assert list(cfg.dynamics.hidden) == [64] and cfg.dynamics.epochs == 3
    # a committed results file (a bound-selected sampling model) reads as it ran
    recorded = json.loads((REPO_ROOT / "results" / "pendulum_disc.json").read_text())["config"]
    assert recorded["dynamics"]["continuity"] == "sampling"
    cfg = config_from_record(recorded)
    assert make_continuity(cfg.dynamics.continuity) == SamplingPenalty(
        lipschitz=recorded["dynamics"]["lipschitz"], weight=recorded["dynamics"]["penalty_weight"],
        sigma=recorded["dynamics"]["sampling_sigma"], num_samples=recorded["dynamics"]["num_samples"],
        fraction=recorded["dynamics"]["penalty_fraction"])
    assert cfg.dynamics.selection.mode == "bound"


@dataclass
class Toy(Continuity):
    """A toy option: plain MSE plus ``strength · E[g(x)²]``."""

    strength: float = 1.0

    def validate(self, path: str = "dynamics.continuity") -> None:
        check(self.strength >= 0, f"{path}.strength", "a non-negative number", self.strength)

    def terms(self, batch: FitBatch) -> dict[str, torch.Tensor]:
        return {"loss_dynamics": batch.mse.mean(), "loss_toy": self.strength * batch.gx.pow(2).mean()}

    def figures(self, loss, data) -> dict:
        return {"toy_strength": self.strength}


def test_a_new_option_registered_in_a_test_is_picked_up_by_make_continuity_without_touching_other_modules(
        monkeypatch, tmp_path):
    monkeypatch.setitem(CONTINUITY, "toy", Toy)  # the registry line
    assert make_continuity({"name": "toy", "strength": 2}) == Toy(2.0)
    with pytest.raises(ConfigError, match=r"^dynamics\.continuity\.strength: expected a non-negative number, got -1\.0$"):
        make_continuity({"name": "toy", "strength": -1})
    # the pipeline's dynamics training uses it, and records its figures
    data = make_transitions(256)
    dcfg = OmegaConf.structured(DynamicsConfig(continuity={"name": "toy", "strength": 2.0}, hidden=[16]))
    model, figures = train_dynamics(data[:200], data[200:], dcfg, seed=0, max_steps=3, progress=False)
    assert figures["continuity"] == "toy" and figures["toy_strength"] == 2.0 and figures["spectral_cap_bound"] is None
    # its YAML: one file in conf/dynamics/continuity, starting from the class's defaults
    conf = tmp_path / "conf"
    shutil.copytree(REPO_ROOT / "conf", conf)
    (conf / "dynamics" / "continuity" / "toy.yaml").write_text(
        "defaults:\n  - /continuity_defaults/toy@_here_\n  - _self_\n")
    try:
        cfg = compose_cfg("dynamics/continuity=toy", "dynamics.continuity.strength=3", conf=conf)
        validate_config(cfg)
        assert OmegaConf.to_container(cfg.dynamics.continuity) == {"name": "toy", "strength": 3.0}
    finally:
        ConfigStore.instance().repo["continuity_defaults"].pop("toy.yaml", None)
