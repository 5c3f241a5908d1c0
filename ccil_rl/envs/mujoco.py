"""Gymnasium's v5 MuJoCo locomotion envs as batched TorchRL envs (one row per independent episode).

Rows are the sub-envs of a gymnasium ``SyncVectorEnv`` in same-step autoreset mode, so one batched policy
call acts in all of them; TorchRL writes the true terminal observation into ``("next", "observation")``.
Observations are float32 and only ``observation`` is kept (the envs' info entries are dropped).
"""
from __future__ import annotations

import gymnasium as gym
from torchrl.envs import DoubleToFloat, EnvBase, SelectTransform, TransformedEnv

from ccil_rl.errors import ConfigError

GYM_IDS = {
    "hopper": "Hopper-v5",
    "halfcheetah": "HalfCheetah-v5",
    "ant": "Ant-v5",
    "walker2d": "Walker2d-v5",
}
DIMS = {"hopper": (11, 3), "halfcheetah": (17, 6), "ant": (105, 8), "walker2d": (17, 6)}
EPISODE_STEPS = 1000


class DropInfo(gym.Wrapper):
    """Empty info dicts, so the vector env has nothing to merge per step (no info entry is kept anyway)."""

    def step(self, action):
        obs, reward, terminated, truncated, _ = self.env.step(action)
        return obs, reward, terminated, truncated, {}

    def reset(self, **kwargs):
        return self.env.reset(**kwargs)[0], {}


def make_mujoco_env(task: str, num_envs: int = 1, seed: int = 0) -> EnvBase:
    """``num_envs`` seeded episodes of ``task`` (one of :data:`GYM_IDS`) with the envs' own termination."""
    if task not in GYM_IDS:
        raise ConfigError(f"mujoco task '{task}' unknown; known: {', '.join(GYM_IDS)}")
    if num_envs < 1:
        raise ConfigError(f"num_envs must be >= 1, got {num_envs}")
    from torchrl.envs import GymWrapper

    gym_id = GYM_IDS[task]
    vector = gym.vector.SyncVectorEnv(
        [lambda: DropInfo(gym.make(gym_id, max_episode_steps=EPISODE_STEPS)) for _ in range(num_envs)],
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    env = GymWrapper(vector)
    env.set_seed(seed)
    return TransformedEnv(env, DoubleToFloat()).append_transform(SelectTransform("observation"))
