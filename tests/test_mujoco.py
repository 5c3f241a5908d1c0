"""MuJoCo domain: batched v5 envs, the SAC expert's weights, the paper's D4RL data, resumable SAC training."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest
import torch
from omegaconf import OmegaConf
from torchrl.envs.utils import check_env_specs

from ccil_rl.config import compose_config
from ccil_rl.data.demos import load_demonstrations, validate_demonstrations
from ccil_rl.datasets import PAPER_DATA, paper_data_path
from ccil_rl.envs.mujoco import MujocoOracle, make_gym_env, make_mujoco_env
from ccil_rl.errors import ConfigError, DataError
from ccil_rl.experts import sac
from ccil_rl.run.stages import prepare_demonstrations
from ccil_rl.run.task import make_task
from ccil_rl.tasks import get_task

ROOT = Path(__file__).resolve().parents[1]


def test_env_is_batched_float32_and_passes_spec_check():
    env = make_mujoco_env("hopper", num_envs=3, seed=0)
    assert env.batch_size == torch.Size([3])
    check_env_specs(env)
    rollout = env.rollout(5, break_when_any_done=False)
    assert rollout["observation"].dtype == torch.float32
    assert set(rollout.keys()) == {"observation", "action", "done", "terminated", "truncated", "next"}


def test_seeded_envs_reproduce_and_rows_differ():
    first = make_mujoco_env("walker2d", num_envs=2, seed=7).reset()["observation"]
    again = make_mujoco_env("walker2d", num_envs=2, seed=7).reset()["observation"]
    other = make_mujoco_env("walker2d", num_envs=2, seed=8).reset()["observation"]
    assert torch.equal(first, again)
    assert not torch.equal(first[0], first[1])
    assert not torch.equal(first, other)


def test_terminal_observation_is_kept_at_autoreset():
    env = make_mujoco_env("hopper", num_envs=2, seed=0)
    rollout = env.rollout(200, break_when_any_done=False)
    row, step = torch.nonzero(rollout["next", "done"].squeeze(-1))[0].tolist()
    assert rollout["next", "terminated"][row, step]
    terminal, restarted = rollout["next", "observation"][row, step], rollout["observation"][row, step + 1]
    assert not torch.allclose(terminal, restarted)
    assert restarted[0] > 1.2  # a fresh hopper stands at ~1.25 m


def test_unknown_task_and_bad_batch_are_one_line_errors():
    with pytest.raises(ConfigError, match="unknown"):
        make_mujoco_env("humanoid")
    with pytest.raises(ConfigError, match="num_envs"):
        make_mujoco_env("hopper", num_envs=0)


@pytest.mark.parametrize("name,obs_dim,action_dim,demos", [
    ("hopper", 11, 3, 25), ("halfcheetah", 17, 6, 50), ("ant", 27, 8, 10), ("walker2d", 17, 6, 20)])
def test_task_specs(name, obs_dim, action_dim, demos):
    task = get_task(name)
    assert (task.obs_dim, task.action_dim, task.num_demos, task.horizon) == (obs_dim, action_dim, demos, 1000)
    assert task.true_dynamics is None and task.success_fn is None


def test_ant_observation_has_27_values_without_contact_forces():
    """Ant-v5 without its 78 contact forces: the 27 values the paper's D4RL data had in effect (its forces were
    all zero), in the env, the task spec and the oracle alike."""
    env = make_mujoco_env("ant", num_envs=2, seed=0)
    assert env.observation_spec["observation"].shape == (2, 27)
    assert env.rollout(3, break_when_any_done=False)["next", "observation"].shape == (2, 3, 27)
    assert get_task("ant").obs_dim == 27
    assert "leaves out the contact forces" in get_task("ant").description
    oracle = MujocoOracle("ant")
    assert oracle.obs_dim == 27 and oracle.hidden == 2  # the torso's x and y


def _foot_frictions(env) -> list[float]:
    model = env.model if isinstance(env, MujocoOracle) else env.unwrapped.model
    return [float(model.geom_friction[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)][0])
            for name in ("foot_geom", "foot_left_geom")]


def test_the_paper_data_run_walker2d_on_the_model_they_were_recorded_with():
    """D4RL's Walker2d data come from gym's v2 model (right foot friction 0.9, left 1.9); v5 sets both to 1.9.
    data=d4rl_paper chooses the D4RL-era files for the env and the oracle; every other run keeps v5's."""
    import numpy as np

    assert _foot_frictions(make_gym_env("walker2d")) == [1.9, 1.9]
    assert _foot_frictions(make_gym_env("walker2d", "d4rl")) == [0.9, 1.9]
    assert _foot_frictions(MujocoOracle("walker2d", model="d4rl")) == [0.9, 1.9]
    cfg = compose_config(["task=walker2d", "data=d4rl_paper"])
    assert cfg.task.mujoco_model == "d4rl" and compose_config(["task=walker2d"]).task.mujoco_model == "v5"
    task = make_task(cfg)
    assert _foot_frictions(task.make_env(2, 0).base_env._env.envs[0]) == [0.9, 1.9]
    env = make_gym_env("walker2d", "d4rl")  # the task's oracle reproduces that model's steps
    obs, _ = env.reset(seed=3)
    for step in range(10):
        action = np.full(6, 0.2 * (-1) ** step, dtype=np.float32)
        nxt, *_ = env.step(action)
        np.testing.assert_allclose(task.oracle_dynamics(torch.tensor(obs), torch.tensor(action)).numpy(), nxt, atol=1e-5)
        obs = nxt


def test_ant_expert_trained_with_contact_forces_acts_on_the_27_values():
    """The committed Ant weights take the 105-value observation; the expert feeds them zeros for the contact
    forces (as in the paper's D4RL data), so it acts on the env's 27 values and still walks forward."""
    weights = json.loads(sac.expert_weights_path("ant").with_suffix(".json").read_text())
    expert = get_task("ant").make_expert()
    assert list(expert.in_keys) == ["observation"] and list(expert.out_keys) == ["action"]
    obs = torch.randn(4, 27)
    padded = torch.cat((obs, torch.zeros(4, weights["obs_dim"] - 27)), -1)
    net = sac.make_actor_net(weights["obs_dim"], 8, weights["hidden"])
    net.load_state_dict(torch.load(sac.expert_weights_path("ant"), weights_only=True))
    torch.testing.assert_close(expert(observation=obs), torch.tanh(net(padded)[0]))
    env = make_mujoco_env("ant", num_envs=2, seed=0)
    with torch.no_grad():
        rollout = env.rollout(50, expert, break_when_any_done=False)
    assert rollout["action"].shape == (2, 50, 8) and rollout["action"].abs().max() <= 1
    assert not rollout["next", "terminated"].any()
    assert (rollout["next", "observation"][..., 13].mean(-1) > 1).all()  # the torso's x velocity: it walks forward


def test_an_expert_wider_than_its_env_is_zero_padded_and_a_narrower_one_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(sac, "WEIGHTS_DIR", tmp_path)
    net = sac.make_actor_net(7, 2, [16])
    torch.save(net.state_dict(), sac.expert_weights_path("hopper"))
    sac.expert_weights_path("hopper").with_suffix(".json").write_text(
        json.dumps({"obs_dim": 7, "action_dim": 2, "hidden": [16]}))
    obs = torch.randn(3, 5)
    torch.testing.assert_close(sac.load_sac_expert("hopper", obs_dim=5)(observation=obs),
                               torch.tanh(net(torch.cat((obs, torch.zeros(3, 2)), -1))[0]))
    with pytest.raises(DataError, match="take 7 observation values, the env gives 11"):
        sac.load_sac_expert("hopper")


def test_missing_expert_weights_say_how_to_train(tmp_path, monkeypatch):
    monkeypatch.setattr(sac, "WEIGHTS_DIR", tmp_path)
    with pytest.raises(DataError, match="train_mujoco_expert.py --task ant"):
        sac.load_sac_expert("ant")


def test_expert_weights_round_trip(tmp_path, monkeypatch):
    monkeypatch.setattr(sac, "WEIGHTS_DIR", tmp_path)
    net = sac.make_actor_net(11, 3, [32, 32])
    torch.save(net.state_dict(), sac.expert_weights_path("hopper"))
    sac.expert_weights_path("hopper").with_suffix(".json").write_text(
        json.dumps({"obs_dim": 11, "action_dim": 3, "hidden": [32, 32]}))
    expert = sac.load_sac_expert("hopper")
    obs = torch.randn(5, 11)
    action = expert(observation=obs)
    assert torch.allclose(action, torch.tanh(net(obs)[0]))
    assert action.abs().max() < 1


@pytest.mark.parametrize("task,episodes,transitions", [("hopper", 25, 24155 - 25), ("walker2d", 20, 20000 - 20)])
def test_paper_data_loads_and_validates(task, episodes, transitions):
    demos = load_demonstrations(paper_data_path(task))
    spec = get_task(task)
    validate_demonstrations(demos, obs_dim=spec.obs_dim, action_dim=spec.action_dim,
                            action_low=spec.action_low, action_high=spec.action_high)
    assert demos["episode"].unique().numel() == episodes
    assert demos.shape[0] == transitions
    assert (ROOT / "ccil_rl" / "datasets" / "d4rl" / "README.md").read_text().count("CC BY 4.0") >= 1


def test_paper_data_source_in_pipeline():
    cfg = OmegaConf.create({"task": {"name": "hopper", "demos": 3}, "budget": {"demos": None},
                            "data": {"source": "d4rl_paper", "path": None}})
    demos = prepare_demonstrations(cfg, get_task("hopper"))
    assert demos["episode"].unique().numel() == 3


def test_paper_data_only_for_hopper_and_walker():
    assert set(PAPER_DATA) == {"hopper", "walker2d"}
    with pytest.raises(ConfigError, match="hopper, walker2d"):
        paper_data_path("ant")


def test_sac_training_resumes_from_its_checkpoint(tmp_path):
    common = [sys.executable, str(ROOT / "scripts" / "train_mujoco_expert.py"), "--task", "hopper",
              "--total-steps", "600", "--random-steps", "200", "--frames-per-batch", "200", "--hidden", "32", "32",
              "--buffer-size", "1000", "--batch-size", "32", "--eval-every", "400", "--checkpoint-every", "200",
              "--checkpoint-dir", str(tmp_path / "ckpt"), "--weights-dir", str(tmp_path / "weights"),
              "--portable-dir", str(tmp_path / "portable")]
    first = subprocess.run(common + ["--stop-after", "400"], capture_output=True, text=True, check=True)
    assert "stopped at 400 env steps" in first.stdout
    state = torch.load(tmp_path / "ckpt" / "state.pt", weights_only=True)
    assert state["frames"] == 400 and state["updates"] == 400  # updates start once the random steps are in
    second = subprocess.run(common, capture_output=True, text=True, check=True)
    assert "resumed at 400 env steps (400 transitions)" in second.stdout
    assert "stopped at 600 env steps" in second.stdout
    info = json.loads((tmp_path / "weights" / "hopper_sac.json").read_text())
    assert info["env_steps"] == 400 and info["hidden"] == [32, 32]
    third = subprocess.run(common, capture_output=True, text=True, check=True)
    assert "already trained for 600 steps" in third.stdout


def test_sac_training_resumes_from_the_portable_state_alone(tmp_path):
    """Without the full checkpoint (another machine), training continues from the buffer-less state: same step
    and update counts, and no update until the buffer holds --random-steps transitions of the current policy."""
    common = [sys.executable, str(ROOT / "scripts" / "train_mujoco_expert.py"), "--task", "hopper",
              "--total-steps", "800", "--random-steps", "400", "--frames-per-batch", "200", "--hidden", "32", "32",
              "--buffer-size", "1000", "--batch-size", "32", "--eval-every", "10000", "--checkpoint-every", "200",
              "--checkpoint-dir", str(tmp_path / "ckpt"), "--weights-dir", str(tmp_path / "weights"),
              "--portable-dir", str(tmp_path / "portable")]
    subprocess.run(common + ["--stop-after", "400"], capture_output=True, text=True, check=True)
    portable = torch.load(tmp_path / "portable" / "hopper.pt", weights_only=True)
    assert portable["frames"] == 400 and portable["updates"] == 200
    shutil.rmtree(tmp_path / "ckpt")
    second = subprocess.run(common, capture_output=True, text=True, check=True)
    assert "resumed at 400 env steps from" in second.stdout and "without its replay buffer" in second.stdout
    state = torch.load(tmp_path / "ckpt" / "state.pt", weights_only=True)
    assert state["frames"] == 800 and state["updates"] == 400  # the batch at 600 only refilled the buffer


@pytest.mark.parametrize("task", ["hopper", "halfcheetah", "ant", "walker2d"])
def test_the_oracle_reproduces_the_simulators_next_observation(task):
    """Resetting MuJoCo to an observation and stepping it gives the env's own next observation; rows whose
    observed velocities sit at the clip are reported as unknown (NaN), never as a wrong state."""
    import numpy as np

    env = make_gym_env(task)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (get_task(task).obs_dim,)
    oracle = get_task(task).oracle_dynamics
    rng = np.random.default_rng(0)
    known = 0
    for _ in range(15):
        action = (0.3 * rng.uniform(-1, 1, env.action_space.shape)).astype(np.float32)
        nxt, _, terminated, _, _ = env.step(action)
        pred = oracle(torch.tensor(obs), torch.tensor(action)).numpy()
        if np.isfinite(pred).all():
            known += 1
            np.testing.assert_allclose(pred, nxt, atol=1e-5)
        else:
            assert np.isnan(pred).all() and np.abs(obs[-env.unwrapped.model.nv:]).max() >= 10 - 1e-6
        obs = nxt
        if terminated:
            break
    assert known > 0


def test_labels_of_a_mujoco_task_get_oracle_errors_from_the_simulator():
    from ccil_rl.modules.dynamics import ResidualDynamics
    from ccil_rl.run.stages import generate_labels

    task = get_task("hopper")
    demos = load_demonstrations(paper_data_path("hopper"))[:300]
    model = ResidualDynamics(11, 3, hidden=(32,)).fit_normalization(demos)
    lcfg = OmegaConf.create({"dynamics": "learned", "mode": "backtrack", "solver": "explicit", "init": "target", "num_draws": 1,
                             "action_noise": 0.0, "tolerance": 1e-5, "max_iterations": 10, "max_distance": None,
                             "error_quantile": None})
    _, stats = generate_labels(demos, lcfg, task, model=model, seed=0)
    assert 0 < stats["oracle_labels"] <= stats["accepted"]
    assert stats["oracle_label_error_mean"] > 0 and stats["oracle_label_error_quantiles"]["max"] >= stats["oracle_label_error_mean"]


def test_mujoco_labels_get_a_certificate_from_finite_differences_of_the_simulator():
    """With no gradients through MuJoCo, the truth's local Lipschitz figures come from central differences of
    the simulator; every determined label gets a finite bound and the clipped rows are counted apart."""
    from ccil_rl.modules.dynamics import ResidualDynamics
    from ccil_rl.run.stages import generate_labels
    from ccil_rl.robustness import label_certificates

    task = get_task("hopper")
    demos = load_demonstrations(paper_data_path("hopper"))[:200]
    model = ResidualDynamics(11, 3, hidden=(32,)).fit_normalization(demos).requires_grad_(False)
    lcfg = OmegaConf.create({"dynamics": "learned", "mode": "backtrack", "solver": "explicit", "init": "target", "num_draws": 1,
                             "action_noise": 0.0, "tolerance": 1e-5, "max_iterations": 10, "max_distance": None,
                             "error_quantile": None})
    labels, stats = generate_labels(demos, lcfg, task, model=model, seed=0)
    cert = label_certificates(labels, demos, model, task.oracle_dynamics, mode="backtrack", solver="explicit",
                              differentiable=False)
    assert cert["true_lipschitz_from"] == "central finite differences of the simulator"
    assert cert["labels"] + cert["undetermined"] == stats["accepted"] and cert["labels"] > 0
    assert 0.0 <= cert["within_bound_fraction"] <= 1.0
    assert cert["true_state_lipschitz_mean"] > 0 and cert["bound"]["max"] < float("inf")
