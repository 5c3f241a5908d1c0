"""The batched MuJoCo vector env against gymnasium's own ``SyncVectorEnv`` of the same sub-envs, bit for bit."""
from __future__ import annotations

from functools import partial

import gymnasium as gym
import numpy as np
import pytest
import torch

from ccil_rl.envs.blocks import reseeded_blocks
from ccil_rl.envs.mujoco import GYM_IDS, DropInfo, make_gym_env, make_mujoco_env
from ccil_rl.envs.mujoco_vector import MujocoVectorEnv
from ccil_rl.errors import ConfigError
from ccil_rl.transforms import kick_qvel

GYMNASIUM = partial(gym.vector.SyncVectorEnv, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
ENTRIES = ["observation", "action", ("next", "observation"), ("next", "reward"), ("next", "done"),
           ("next", "terminated"), ("next", "truncated")]


def _random_rollout(env, steps: int, seed: int = 0):
    """``steps`` steps of seeded uniform actions in [-1, 1], through autoresets."""
    generator = torch.Generator().manual_seed(seed)
    shape = env.action_spec.shape

    def policy(td):
        return td.set("action", 2 * torch.rand(shape, generator=generator) - 1)

    with torch.no_grad():
        return env.rollout(steps, policy, break_when_any_done=False)


def _assert_same_rollouts(ours, theirs) -> None:
    for key in ENTRIES:
        assert torch.equal(ours[key], theirs[key]), key


@pytest.mark.parametrize("task", list(GYM_IDS))
def test_fast_mujoco_env_matches_gymnasium_step_for_step(task):
    """300 random steps of 4 rows: the same observations, rewards and flags, terminations and autoresets included."""
    ours, theirs = make_mujoco_env(task, 4, seed=3), make_mujoco_env(task, 4, seed=3, vector_env=GYMNASIUM)
    assert isinstance(ours.base_env._env, MujocoVectorEnv) and not isinstance(theirs.base_env._env, MujocoVectorEnv)
    assert ours.full_observation_spec == theirs.full_observation_spec
    assert ours.full_action_spec == theirs.full_action_spec and ours.full_reward_spec == theirs.full_reward_spec
    assert ours.full_done_spec == theirs.full_done_spec
    rollout = _random_rollout(ours, 300)
    _assert_same_rollouts(rollout, _random_rollout(theirs, 300))
    assert rollout["next", "terminated"].any() == (task != "halfcheetah")  # the episodes end and restart


def test_fast_mujoco_env_truncates_at_the_episode_limit_as_gymnasium():
    rollout = _random_rollout(make_mujoco_env("halfcheetah", 2, seed=1), 1003)
    reference = make_mujoco_env("halfcheetah", 2, seed=1, vector_env=GYMNASIUM)
    _assert_same_rollouts(rollout, _random_rollout(reference, 1003))
    assert torch.nonzero(rollout["next", "truncated"].squeeze(-1)).tolist() == [[0, 999], [1, 999]]


def test_reseeded_blocks_of_the_fast_env_match_gymnasiums():
    """``reseeded_blocks`` reseeds the vector env's sub-envs through ``reset(seed=[...])``; both give the same rows."""
    def blocked(vector_env):
        return reseeded_blocks(lambda n, s: make_mujoco_env("hopper", n, s, vector_env=vector_env))(2, 3, 5)

    rollout = _random_rollout(blocked(MujocoVectorEnv), 150, seed=1)
    _assert_same_rollouts(rollout, _random_rollout(blocked(GYMNASIUM), 150, seed=1))
    assert torch.equal(rollout["observation"][:3, 0], rollout["observation"][3:, 0])  # each block starts alike
    assert rollout["next", "done"].any()


@pytest.mark.parametrize("task", list(GYM_IDS))
def test_fast_vector_env_gives_gymnasiums_float64_steps_infos_and_truncations(task):
    """At the gymnasium level, before TorchRL's float32: identical float64 observations and rewards, flags and
    ``final_obs`` infos, with a 60-step limit (truncations), actions beyond the bounds, a velocity kick past the
    observations' clip (Hopper, Walker2d) written into the sub-envs' ``qvel`` as
    :class:`~ccil_rl.transforms.StateKick` does, and a healthy state range for Hopper that the kick leaves."""
    kwargs = {"healthy_state_range": (-8.0, 8.0)} if task == "hopper" else {}
    fns = [lambda: DropInfo(make_gym_env(task, max_episode_steps=60, **kwargs)) for _ in range(3)]
    ours, theirs = MujocoVectorEnv(fns), GYMNASIUM(fns)
    assert (ours.single_observation_space, ours.action_space) == (theirs.single_observation_space, theirs.action_space)
    assert np.array_equal(ours.reset(seed=11)[0], theirs.reset(seed=11)[0])
    rng = np.random.default_rng(0)
    kicks = [torch.Generator().manual_seed(2) for _ in range(2)]
    ends, clipped = 0, False
    for step in range(150):
        if step == 30:
            for env, generator in zip((ours, theirs), kicks):
                kick_qvel(env.envs, 8.0, generator)
        actions = rng.uniform(-1.2, 1.2, theirs.action_space.shape).astype(np.float32)
        mine, reference = ours.step(actions), theirs.step(actions)
        for a, b in zip(mine[:4], reference[:4]):
            assert a.dtype == b.dtype and np.array_equal(a, b), step
        assert mine[4].keys() == reference[4].keys()
        if "final_obs" in reference[4]:
            assert np.array_equal(mine[4]["_final_obs"], reference[4]["_final_obs"])
            assert all(np.array_equal(a, b) for a, b in zip(mine[4]["final_obs"], reference[4]["final_obs"])
                       if b is not None)
        ends += int((reference[2] | reference[3]).sum())
        finals = [obs for obs in reference[4].get("final_obs", ()) if obs is not None]
        clipped |= any((np.abs(obs) == 10.0).any() for obs in [reference[0], *finals])
    assert ends >= 6  # every row reached the limit at least twice, or ended earlier
    assert clipped == (task in ("hopper", "walker2d"))


def test_the_fast_env_refuses_sub_envs_it_cannot_step():
    with pytest.raises(ConfigError, match="contact forces"):
        MujocoVectorEnv([lambda: gym.make("Ant-v5", max_episode_steps=10)])
    with pytest.raises(ConfigError, match="TimeLimit"):
        MujocoVectorEnv([lambda: make_gym_env("hopper").unwrapped])
    with pytest.raises(ConfigError, match="one configuration"):
        MujocoVectorEnv([lambda: gym.make("Swimmer-v5", max_episode_steps=10)])
    with pytest.raises(ConfigError, match="one configuration"):
        MujocoVectorEnv([lambda w=w: make_gym_env("hopper", max_episode_steps=10, ctrl_cost_weight=w)
                         for w in (1e-3, 0.0)])
    with pytest.raises(gym.error.ResetNeeded):
        MujocoVectorEnv([lambda: make_gym_env("hopper", max_episode_steps=10)]).step(np.zeros((1, 3), np.float32))
