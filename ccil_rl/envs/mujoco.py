"""Gymnasium's v5 MuJoCo locomotion envs as batched TorchRL envs (one row per independent episode).

Rows are the sub-envs of a gymnasium ``SyncVectorEnv`` in same-step autoreset mode, so one batched policy
call acts in all of them; TorchRL writes the true terminal observation into ``("next", "observation")``.
Observations are float32 and only ``observation`` is kept (the envs' info entries are dropped). Ant's leaves out
the contact forces (27 values), as they were in effect in the paper's D4RL data (see :data:`GYM_KWARGS`).
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from torchrl.envs import DoubleToFloat, EnvBase, SelectTransform, TransformedEnv

from ccil_rl.errors import ConfigError

GYM_IDS = {
    "hopper": "Hopper-v5",
    "halfcheetah": "HalfCheetah-v5",
    "ant": "Ant-v5",
    "walker2d": "Walker2d-v5",
}
# gymnasium kwargs per task, used by the envs and the oracle alike. Ant-v5 appends 78 contact forces (cfrc_ext)
# by default; in the paper's D4RL data they were all zero (a mujoco-py 2.0 bug), so its Ant observation, and the
# label threshold ε = 4 measured in it, had 27 effective values: leave them out.
GYM_KWARGS = {"ant": {"include_cfrc_ext_in_observation": False}}
DIMS = {"hopper": (11, 3), "halfcheetah": (17, 6), "ant": (27, 8), "walker2d": (17, 6)}
EPISODE_STEPS = 1000


class DropInfo(gym.Wrapper):
    """Empty info dicts, so the vector env has nothing to merge per step (no info entry is kept anyway)."""

    def step(self, action):
        obs, reward, terminated, truncated, _ = self.env.step(action)
        return obs, reward, terminated, truncated, {}

    def reset(self, **kwargs):
        return self.env.reset(**kwargs)[0], {}


def make_gym_env(task: str, **kwargs) -> gym.Env:
    """The gymnasium env of ``task`` with its :data:`GYM_KWARGS`."""
    return gym.make(GYM_IDS[task], **GYM_KWARGS.get(task, {}), **kwargs)


def make_mujoco_env(task: str, num_envs: int = 1, seed: int = 0) -> EnvBase:
    """``num_envs`` seeded episodes of ``task`` (one of :data:`GYM_IDS`) with the envs' own termination."""
    if task not in GYM_IDS:
        raise ConfigError(f"mujoco task '{task}' unknown; known: {', '.join(GYM_IDS)}")
    if num_envs < 1:
        raise ConfigError(f"num_envs must be >= 1, got {num_envs}")
    from torchrl.envs import GymWrapper

    vector = gym.vector.SyncVectorEnv(
        [lambda: DropInfo(make_gym_env(task, max_episode_steps=EPISODE_STEPS)) for _ in range(num_envs)],
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    env = GymWrapper(vector)
    env.set_seed(seed)
    return TransformedEnv(env, DoubleToFloat()).append_transform(SelectTransform("observation"))


class MujocoOracle:
    """The simulator's own next observation from any observation: ``(obs, action) -> next_obs``.

    The v5 observations hold ``qpos`` without the torso's x (and, for Ant, y) position, then ``qvel``; the
    omitted positions do not change the dynamics, so setting the simulator to ``(0, obs)`` and stepping it
    gives the true next observation. Hopper and Walker2d clip the observed velocities to ±10: a row with a
    velocity at the clip does not determine the state, and its next observation is NaN (unknown). One row at
    a time on one env (no gradients): used for oracle label errors, where the learned model is checked
    against the truth at generated states.
    """

    VELOCITY_CLIP = {"hopper": 10.0, "walker2d": 10.0}

    def __init__(self, task: str) -> None:
        if task not in GYM_IDS:
            raise ConfigError(f"mujoco task '{task}' unknown; known: {', '.join(GYM_IDS)}")
        self.env = make_gym_env(task).unwrapped
        self.env.reset(seed=0)
        model = self.env.model
        self.nq, self.nv = model.nq, model.nv
        # positions left out of the observation (the observation is the rest of qpos, then qvel)
        self.hidden = self.nq + self.nv - self.env.observation_space.shape[0]
        self.velocity_clip = self.VELOCITY_CLIP.get(task)

    def __call__(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        obs = observation.detach().double().cpu().numpy().reshape(-1, observation.shape[-1])
        act = action.detach().cpu().numpy().reshape(-1, action.shape[-1])
        visible = self.nq - self.hidden
        out = np.empty((obs.shape[0], self.env.observation_space.shape[0]), dtype=np.float32)
        for i in range(obs.shape[0]):
            qvel = obs[i, visible:visible + self.nv]
            if self.velocity_clip is not None and np.abs(qvel).max() >= self.velocity_clip - 1e-6:
                out[i] = np.nan
                continue
            self.env.set_state(np.concatenate((np.zeros(self.hidden), obs[i, :visible])), qvel)
            out[i] = self.env.step(act[i])[0]
        return torch.from_numpy(out).reshape(*observation.shape[:-1], -1)
