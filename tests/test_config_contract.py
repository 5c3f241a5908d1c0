"""The config contract: every field is documented, every rule rejects a bad value naming the field, the hash
leaves out exactly the fields that do not affect results and stays what it was, and docs/config.md is current."""
from __future__ import annotations

import copy
import re
import typing

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from ccil_rl.config import Config, register_configs, validate_config
from ccil_rl.config_docs import COMMAND, PATH, render
from ccil_rl.config_fields import CURRENT, walk
from ccil_rl.errors import ConfigError
from ccil_rl.run.cache import config_hash

from conftest import REPO_ROOT

ENTRIES = list(walk(Config))
RULED = [e for e in ENTRIES if e.rule is not None]
LEAVES = [e for e in ENTRIES if not e.is_group]


def compose_cfg(*overrides: str):
    register_configs()
    with initialize_config_dir(config_dir=str(REPO_ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.fixture(scope="module")
def default_cfg():
    return compose_cfg()


def _plain(value):
    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value


def _other_value(entry, value):
    """A value of ``entry``'s type that differs from ``value``."""
    if value is None:
        inner = next(a for a in typing.get_args(entry.hint) if a is not type(None))
        return {int: 1, float: 0.5, str: "other"}.get(inner, [1])
    if isinstance(value, bool):
        return not value
    if isinstance(value, (int, float)):
        return value + 1
    if isinstance(value, str):
        return f"{value}_other"
    if isinstance(value, list):
        return value + value[:1] if value else [1]
    if isinstance(value, dict):
        return {"name": "none"} if value.get("name") != "none" else {"name": "spectral"}
    raise TypeError(f"{entry.path}: no other value for {value!r}")


def test_every_schema_field_has_a_one_line_doc():
    undocumented = [e.path for e in ENTRIES if not e.doc.strip() or "\n" in e.doc]
    assert not undocumented, undocumented


def test_the_default_config_passes_every_rule(default_cfg):
    cfg = copy.deepcopy(default_cfg)
    validate_config(cfg)
    for entry in RULED:
        assert entry.rule.holds(_plain(OmegaConf.select(cfg, entry.path))), entry.path


@pytest.mark.parametrize("entry", RULED, ids=[e.path for e in RULED])
def test_every_field_with_a_rule_rejects_a_bad_value_with_an_error_naming_the_field(entry, default_cfg):
    cfg = copy.deepcopy(default_cfg)
    bad = entry.rule.example_bad()
    assert not entry.rule.holds(bad)
    OmegaConf.update(cfg, entry.path, bad)
    with pytest.raises(ConfigError, match=rf"^{re.escape(entry.path)}: expected {re.escape(entry.rule.wants)}, got "):
        validate_config(cfg)


def test_the_hash_leaves_out_the_fields_it_always_left_out_and_a_later_field_at_its_earlier_value():
    # changing either set changes the hash of results already on disk
    outermost = {e.path for e in ENTRIES if not e.affects_results and "." not in e.path}
    # (protocol and shared_cache came later; being out of the hash, they left every hash as it was)
    assert outermost == {"progress", "resume", "seeds", "logger", "threads", "video", "checkpoint_every",
                         "protocol", "shared_cache"}
    assert {e.path: e.earlier for e in ENTRIES if e.earlier is not CURRENT} == {
        "policy.obs_std_eps": 0.0, "policy.obs_scaler_on": "training_set", "dynamics.obs_std_eps": 0.0, "task.env_id": None, "task.entry_point": None, "task.env_kwargs": {},
        "task.max_episode_steps": None, "task.success_key": None, "task.expert": None, "task.true_dynamics": None,
        "data.chunk_episodes": 250,  # every count collected before it fitted in one chunk of 250
        "budget.max_certificate_labels": None, "task.observe_progress": True,
        "labels.max_transitions": None, "task.actuation_noise_rpm": None, "task.mujoco_model": "v5",
        "budget.max_label_error_transitions": None}


def test_changing_progress_keeps_the_hash_and_changing_policy_lr_changes_it(default_cfg):
    cfg = copy.deepcopy(default_cfg)
    digest = config_hash(cfg)
    cfg.progress = not cfg.progress
    assert config_hash(cfg) == digest
    cfg.policy.lr = 2 * cfg.policy.lr
    assert config_hash(cfg) != digest


@pytest.mark.parametrize("entry", LEAVES, ids=[e.path for e in LEAVES])
def test_the_hash_changes_with_a_field_exactly_when_it_affects_results(entry, default_cfg):
    cfg = copy.deepcopy(default_cfg)
    digest = config_hash(cfg)
    OmegaConf.update(cfg, entry.path, _other_value(entry, _plain(OmegaConf.select(cfg, entry.path))), merge=False)
    assert (config_hash(cfg) != digest) == entry.affects_results


# These pin the config hash of results already on disk: a change here makes every finished seed of these
# configs run again.
PINNED_HASHES = {
    # pendulum_cont's selection record (results/selection/pendulum_cont.json) moved its defaults: noisebc.sigma 0.003,
    # labels.solver newton (the default task, so the spectral pin below moved with it)
    ("task=pendulum_cont",): "e8b9e9ca38957267",
    # data=d4rl_paper sets task.mujoco_model=d4rl (the model files its data were recorded with): a new hash; its
    # selection's winners (conf/task_data/hopper_d4rl_paper.yaml) are undone explicitly, so the pin stays
    ("task=hopper", "data=d4rl_paper", "noisebc.sigma=0.01", "labels.solver=explicit"): "9e9e4ad74006c877",
    ("dynamics=spectral", "dynamics.continuity.cap=1.5"): "583ad4580468ef5e",
    # drone_hover's selection record moved its defaults (500 demonstrations at 100 RPM, the exact root); the pin
    # keeps the earlier ones explicitly, so its hash is the one it was
    ("task=drone_hover", "budget=smoke", "policy.obs_std_eps=1e-3", "task.demos=null", "task.actuation_noise_rpm=null",
     "labels.solver=explicit", "progress=false", "seeds=[1,2]"): "b8acf7c0f075a2f3",
}


@pytest.mark.parametrize("overrides", list(PINNED_HASHES), ids=[" ".join(o) for o in PINNED_HASHES])
def test_the_hash_of_a_composed_config_is_what_it_was(overrides):
    cfg = compose_cfg(*overrides)
    validate_config(cfg)  # as a run hashes it: the continuity node reduced to its option's settings
    assert config_hash(cfg) == PINNED_HASHES[overrides]


def test_docs_config_md_is_current():
    assert PATH.read_text() == render(), f"docs/config.md is stale: run {COMMAND}"
