"""task=gym: a task read off any gymnasium env's spaces, run end to end from an npz file and from a local Minari
dataset on envs the package has no module for (MuJoCo InvertedPendulum-v5, classic-control Pendulum-v1)."""
from __future__ import annotations

import json

import gymnasium as gym
import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict.nn import TensorDictModule

from ccil_rl import schema
from ccil_rl.config import register_configs, validate_config
from ccil_rl.run import run
from ccil_rl.run.stages import evaluate, prepare_demonstrations
from ccil_rl.run.task import make_task

from conftest import REPO_ROOT
from gym_envs import (inverted_pendulum_controller, pendulum_controller, point_reach_expert, rollouts, write_minari,
                      write_npz)
from test_report import schema_problems

FAST = ["budget=smoke", "seeds=[0]", "progress=false", "logger.backend=none", "threads=1", "budget.eval_episodes=2",
        "budget.max_episode_steps=100", "budget.max_policy_steps=50", "dynamics.hidden=[64,64]"]


def compose_cfg(*overrides: str):
    register_configs()
    with initialize_config_dir(config_dir=str(REPO_ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=list(overrides))
    validate_config(cfg)
    return cfg


def test_the_task_is_read_off_the_env_spaces_and_its_resets_are_seeded():
    task = make_task(compose_cfg("task=gym", "task.env_id=Pendulum-v1", "task.max_episode_steps=50"))
    assert task.name == "gym:Pendulum-v1" and (task.obs_dim, task.action_dim, task.horizon) == (3, 1, 50)
    assert task.action_low.tolist() == [-2.0] and task.observation_high.tolist() == [1.0, 1.0, 8.0]
    assert task.make_expert is None and task.true_dynamics is None and task.success_fn is None
    first = task.make_env(3, seed=5).reset()["observation"]
    assert torch.equal(first, task.make_env(3, seed=5).reset()["observation"])
    assert not torch.equal(first, task.make_env(3, seed=6).reset()["observation"])
    assert make_task(compose_cfg("task=gym", "task.env_id=Pendulum-v1")).horizon == 200  # the env's own limit


def test_an_entry_point_env_with_its_expert_true_dynamics_and_success_flag():
    cfg = compose_cfg("task=gym", "task.entry_point=gym_envs:make_point_reach", "task.max_episode_steps=40",
                      "task.success_key=at_goal", "task.expert=gym_envs:point_reach_expert",
                      "task.true_dynamics=gym_envs:point_reach_dynamics", "task.demos=3", "budget.eval_episodes=4")
    task = make_task(cfg)
    assert task.name == "gym:gym_envs:make_point_reach" and task.horizon == 40
    demos = prepare_demonstrations(cfg, task)  # data=expert: collected with task.expert
    assert demos["episode"].unique().numel() == 3 and demos.shape[0] == 3 * 40
    assert torch.allclose(task.true_dynamics(demos["observation"], demos["action"]), demos["next", "observation"],
                          atol=1e-6)
    scores = evaluate(cfg, task, task.make_expert(), seed=0)
    assert scores["success_rate"] == 1.0 and scores["success_rate_at_end"] == 1.0
    slower = make_task(compose_cfg("task=gym", "task.entry_point=gym_envs:make_point_reach", "+task.env_kwargs.dt=0.01",
                                   "task.max_episode_steps=40", "task.success_key=at_goal"))
    rollout = slower.make_env(2, 0).rollout(40, TensorDictModule(point_reach_expert(), ["observation"], ["action"]))
    assert not slower.success_fn(rollout).any()  # env_kwargs reach the env: 40 short steps do not get there


def _check_results(results: dict, task: str, demo_returns: list[float]) -> None:
    assert schema_problems(results, schema.Results) == []
    assert results["task"] == task and results["config"]["task"]["name"] == "gym"
    assert set(results["methods"]) == {"bc", "noisebc", "ccil"} and results["labels"]["accepted"] > 0
    expert = results["expert"]
    assert expert["source"] == "demonstrations" and expert["episodes"] == len(demo_returns)
    assert expert["return_mean"] == pytest.approx(sum(demo_returns) / len(demo_returns), rel=1e-5)


def test_gym_task_end_to_end_on_a_mujoco_env_from_npz(tmp_path):
    episodes = rollouts(lambda: gym.make("InvertedPendulum-v5"), inverted_pendulum_controller, 4, 150)
    path = write_npz(episodes, tmp_path / "inverted_pendulum.npz")
    results = run(compose_cfg("task=gym", "task.env_id=InvertedPendulum-v5", "data=npz", f"data.path={path}", *FAST),
                  tmp_path / "run")
    _check_results(results, "gym:InvertedPendulum-v5", [float(e["rewards"].sum()) for e in episodes])
    assert json.loads((tmp_path / "run" / "results.json").read_text())["expert"]["source"] == "demonstrations"


def test_a_minari_dataset_alone_names_its_env(tmp_path):
    pytest.importorskip("minari")
    episodes = rollouts(lambda: gym.make("Pendulum-v1"), pendulum_controller, 4, 100)
    write_minari(episodes, "test/pendulum/controller-v0", tmp_path / "minari", env_id="Pendulum-v1")
    cfg = compose_cfg("data=minari", "data.dataset_id=test/pendulum/controller-v0", f"data.root={tmp_path / 'minari'}",
                      *FAST)
    assert cfg.task.name == "gym"  # no task given: data=minari picks the generic one
    results = run(cfg, tmp_path / "run")
    _check_results(results, "gym:Pendulum-v1", [float(e["rewards"].sum()) for e in episodes])


def test_the_committed_comparison_has_the_results_schema():
    path = REPO_ROOT / "results" / "gym" / "InvertedDoublePendulum-v5.json"
    results = json.loads(path.read_text())
    assert schema_problems(results, schema.Results) == []
    assert results["seeds"] == [100, 101, 102, 103, 104] and results["budget"] == "paper"
    assert all(m["per_seed"][0]["episodes"] == 100 for m in results["methods"].values())
