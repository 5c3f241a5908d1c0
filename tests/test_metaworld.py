"""MetaWorld (MT1) envs, scripted experts and task specs: specs, fixes, per-row seeding, expert success."""
from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Unbounded
from torchrl.envs import GymWrapper
from torchrl.envs.gym_like import default_info_dict_reader
from torchrl.envs.utils import check_env_specs

from ccil_rl.data.demos import collect_demonstrations, validate_demonstrations
from ccil_rl.domains import metaworld as D
from ccil_rl.envs import metaworld as M
from ccil_rl.experts.metaworld import make_metaworld_expert
from ccil_rl.tasks import TASKS, get_task

pytest.importorskip("metaworld")

TASK_NAMES = [
    "metaworld_coffee_pull", "metaworld_coffee_push", "metaworld_button_press_topdown", "metaworld_drawer_close",
    "metaworld_drawer_open", "metaworld_window_close", "metaworld_push", "metaworld_soccer",
]


def test_env_specs_with_the_relaxed_observation_spec():
    env = M.make_metaworld_env("drawer-close-v3", 2, seed=0)
    check_env_specs(env)
    assert tuple(env.batch_size) == (2,)
    obs_spec = env.observation_spec["observation"]
    assert isinstance(obs_spec, Unbounded) and obs_spec.shape == (2, M.OBS_DIM) and obs_spec.dtype == torch.float32
    assert env.action_spec.shape == (2, M.ACTION_DIM)
    assert (env.action_spec.space.low == -1).all() and (env.action_spec.space.high == 1).all()
    # MetaWorld's own Box is violated by the goal dims, which is what the relaxed spec is for
    raw = gym.make("Meta-World/MT1", env_name="drawer-close-v3", seed=0, disable_env_checker=True)
    obs, _ = raw.reset()
    assert not raw.observation_space.contains(obs)
    assert (raw.observation_space.high[36:] == 0).all() and (obs[36:] != 0).any()
    # a partial reset (TorchRL's "_reset" mask) resets only the masked rows
    td = env.reset()
    for _ in range(5):
        td = env.step_mdp(env.rand_step(td))
    before = td["observation"].clone()
    td["_reset"] = torch.tensor([[True], [False]])
    after = env.reset(td)["observation"]
    assert not torch.allclose(after[0], before[0]) and torch.equal(after[1], before[1])
    env.close()


class _FloatInfoEnv(gym.Env):
    """A stand-in with MetaWorld's kind of info: Python floats and bools, and a nested dict."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        return np.zeros(2, np.float32), {}

    def step(self, action):
        info = {"success": 1.0, "grasp": True, "episode": {"r": 2.5}}
        return np.zeros(2, np.float32), 0.0, False, False, info


def test_info_to_numpy():
    env = M.InfoToNumpy(_FloatInfoEnv())
    env.reset()
    info = env.step(np.zeros(1, np.float32))[-1]
    assert info["success"].dtype == np.float32 and float(info["success"]) == 1.0
    assert info["grasp"].dtype == np.bool_
    assert isinstance(info["episode"]["r"], np.ndarray)
    # TorchRL's info reader needs it: Python floats have no dtype
    spec = {"success": Unbounded(shape=(), dtype=torch.float32)}
    raw = GymWrapper(_FloatInfoEnv())
    raw.set_info_dict_reader(default_info_dict_reader(["success"], spec=spec))
    with pytest.raises(AttributeError, match="dtype"):
        raw.rollout(2)
    fixed = GymWrapper(M.InfoToNumpy(_FloatInfoEnv()))
    fixed.set_info_dict_reader(default_info_dict_reader(["success"], spec=spec))
    assert fixed.rollout(2)["next", "success"].tolist() == [1.0, 1.0]


def test_rows_are_seeded_independently_and_reproducibly():
    expert = make_metaworld_expert("push-v3")
    three = M.make_metaworld_env("push-v3", 3, seed=5).rollout(20, expert)
    two = M.make_metaworld_env("push-v3", 2, seed=5).rollout(20, expert)
    other = M.make_metaworld_env("push-v3", 2, seed=6).reset()["observation"]
    # a row depends on its seed and index only: the first rows of a bigger env are the smaller env's
    assert (three[:2] == two).all()
    first = three["observation"][:, 0]
    assert not torch.allclose(first[0], first[1]) and not torch.allclose(first[1], first[2])
    assert not torch.allclose(first[:2], other)
    assert M.row_seed(0, 1) != M.row_seed(1, 0)
    # each reset draws the row's next configuration (object and goal positions) from its own stream
    row = M.make_metaworld_gym_env("push-v3", M.row_seed(5, 0))
    resets = np.stack([row.reset()[0] for _ in range(4)])
    np.testing.assert_array_equal(resets[0], first[0].numpy())
    assert len({tuple(r[36:39]) for r in resets}) > 1


def _random_episodes(env, episodes: int, steps: int = 25, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(episodes):
        observations = [env.reset()[0]]
        for _ in range(steps):
            observations.append(env.step(rng.uniform(-1, 1, 4).astype(np.float32))[0])
        out.append(np.stack(observations))
    return np.stack(out)


def test_a_returned_row_plays_the_episodes_of_a_newly_built_one():
    pool = M.RowPool(capacity=1)
    fresh = _random_episodes(pool.lend("push-v3", 11), 3)  # never returned: a newly built env's episodes
    used = pool.lend("push-v3", 11)
    _random_episodes(used, 2, seed=1)  # moves its configuration stream and its MuJoCo state on
    used.close()
    used.close()  # a second close (as at garbage collection) does not return it twice
    assert len(pool) == 1
    again = pool.lend("push-v3", 11)
    assert again is used and len(pool) == 0
    np.testing.assert_array_equal(_random_episodes(again, 3), fresh)
    other = pool.lend("push-v3", 12)
    again.close()
    other.close()
    assert len(pool) == 1 and pool.lend("push-v3", 12) is other  # capacity 1 keeps the last returned


def test_batched_env_returns_its_rows_on_close_and_replays_identically():
    expert = make_metaworld_expert("push-v3")
    env = M.make_metaworld_env("push-v3", 2, seed=21)
    first = env.rollout(15, expert)
    env.close()
    rows = {id(r) for r in M.ROW_POOL.idle() if r.key[1] in (M.row_seed(21, 0), M.row_seed(21, 1))}
    assert len(rows) == 2
    env = M.make_metaworld_env("push-v3", 2, seed=21)
    assert {id(r) for r in env._env.envs} == rows
    assert (env.rollout(15, expert) == first).all()
    env.close()


FIRST_ENV_OF_A_PROCESS = """
import gc, weakref
from ccil_rl.envs import metaworld as M
M.ROW_POOL.capacity = 0
env = M.make_metaworld_env("push-v3", 2, seed=5)
rows = [weakref.ref(row) for row in env._env.envs]
env.reset()
env.close()
del env
gc.collect()
print(sum(row() is not None for row in rows))
"""


def test_a_processes_first_metaworld_env_is_freed_once_closed():
    # torchrl keeps an ImportError whose traceback held the frames of the first GymWrapper's construction,
    # and with them that env's rows (about 24 MB each) for the life of the process; only a fresh process sees it
    alive = subprocess.run([sys.executable, "-c", FIRST_ENV_OF_A_PROCESS], capture_output=True, text=True, check=True)
    assert alive.stdout.split()[-1] == "0"


@pytest.mark.parametrize("task", ["metaworld_drawer_close", "metaworld_button_press_topdown"])
def test_expert_succeeds_and_demos_are_valid(task):
    spec = get_task(task)
    env = spec.make_env(2, 0)
    demos = collect_demonstrations(
        env, spec.make_expert(), 2, spec.horizon, success_fn=spec.success_fn, only_successful=True, max_attempts=1
    )
    validate_demonstrations(
        demos, obs_dim=39, action_dim=4, action_low=spec.action_low, action_high=spec.action_high
    )
    assert demos.shape[0] == 2 * M.EPISODE_STEPS
    assert demos["observation"].dtype == torch.float32
    # full 500-step episodes, truncated at the end and never terminated
    done = demos["next", "done"].reshape(2, M.EPISODE_STEPS)
    assert done[:, -1].all() and not done[:, :-1].any() and not demos["next", "terminated"].any()
    env.close()


def test_success_functions():
    success = torch.tensor([[0, 1, 0, 0], [0, 0, 0, 1], [0, 0, 1, 1], [0, 0, 0, 0]], dtype=torch.float32)
    done = torch.zeros(4, 4, 1, dtype=torch.bool)
    done[2, 1] = True  # row 2's first episode ends at step 1: its later success belongs to the next one
    rollout = TensorDict({"next": {"success": success, "done": done}}, batch_size=[4, 4])
    assert D.success_any_step(rollout).tolist() == [True, True, False, False]
    assert D.success_at_end(rollout).tolist() == [False, True, False, False]


def test_expert_handles_batches():
    net = make_metaworld_expert("drawer-close-v3").module
    obs = torch.rand(2, 3, M.OBS_DIM)
    out = net(obs)
    assert out.shape == (2, 3, M.ACTION_DIM) and out.dtype == torch.float32
    assert out.abs().max() <= 1
    torch.testing.assert_close(out[1, 2], net(obs[1, 2]))
    with pytest.raises(ValueError, match="size 39"):
        net(torch.zeros(3, 5))
    with pytest.raises(ValueError, match="no MetaWorld scripted policy"):
        make_metaworld_expert("not-a-task-v3")


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown MetaWorld task"):
        M.make_metaworld_env("push-v2", 1)
    with pytest.raises(ValueError, match="num_envs"):
        M.make_metaworld_env("push-v3", 0)


def test_the_eight_task_specs_build():
    assert sorted(D.TASKS) == sorted(TASK_NAMES)
    for name in TASK_NAMES:
        spec = TASKS[name]
        assert spec is D.TASKS[name] and spec.name == name
        assert (spec.obs_dim, spec.action_dim, spec.horizon, spec.num_demos) == (39, 4, 500, 50)
        assert spec.action_low.tolist() == [-1.0] * 4 and spec.action_high.tolist() == [1.0] * 4
        assert spec.true_dynamics is None and spec.success_fn is D.success_any_step
        assert spec.final_success_fn is D.success_at_end
        assert spec.make_expert().module.task == name.removeprefix("metaworld_").replace("_", "-") + "-v3"


def test_evaluation_reports_success_at_the_last_step_beside_any_step():
    from ccil_rl.evaluation import evaluate_policy

    spec = get_task("metaworld_drawer_close")
    out = evaluate_policy(spec.make_env, spec.make_expert(), episodes=2, max_steps=150, seed=3,
                          success_fn=spec.success_fn, final_success_fn=spec.final_success_fn)
    assert len(out["success_at_end"]) == 2 and out["success_rate_at_end"] == sum(out["success_at_end"]) / 2
    # the flag at the last step implies the flag at some step
    assert all(a <= b for a, b in zip(out["success_at_end"], out["success"]))
    assert "success_at_end" not in evaluate_policy(spec.make_env, spec.make_expert(), episodes=1, max_steps=5, seed=3)


@pytest.mark.slow
@pytest.mark.parametrize("task", TASK_NAMES)
def test_expert_succeeds_on_every_task(task):
    spec = get_task(task)
    env = spec.make_env(5, 123)
    rollout = env.rollout(spec.horizon, spec.make_expert(), break_when_any_done=False)
    assert spec.success_fn(rollout).float().mean() >= 0.8
    env.close()


def test_metaworld_demonstrations_keep_only_successful_episodes():
    from ccil_rl.tasks import get_task

    assert get_task("metaworld_soccer").successful_demos_only
    assert not get_task("pendulum_cont").successful_demos_only
