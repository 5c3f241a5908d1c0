"""Gymnasium's v5 MuJoCo locomotion envs as batched TorchRL envs (one row per independent episode).

Rows are the sub-envs of a :class:`~ccil_rl.envs.mujoco_vector.MujocoVectorEnv`, gymnasium's ``SyncVectorEnv`` in
same-step autoreset mode with a batched ``step``: each row's MuJoCo steps run on its sub-env's own ``MjData``, and
observations, rewards and termination are formed for all rows at once in numpy, bit-identical to the sub-envs' own
``step`` (a 20-row Hopper or Ant env steps about 1.5× as fast, ``benchmarks/mujoco_vector.py``); resets and
seeding are the sub-envs' own. One batched policy call acts in all rows; TorchRL writes the true terminal
observation into ``("next", "observation")``.
Observations are float32 and only ``observation`` is kept (the envs' info entries are dropped). Ant's leaves out
the contact forces (27 values), as they were in effect in the paper's D4RL data (see :data:`GYM_KWARGS`); with
``model="d4rl"`` the envs run the model files the D4RL data were recorded with (:data:`MODELS`).
"""
from __future__ import annotations

from typing import Callable

import gymnasium as gym
import mujoco
import mujoco.rollout
import numpy as np
import torch
from torchrl.envs import DoubleToFloat, EnvBase, SelectTransform, TransformedEnv

from ccil_rl.envs.mujoco_vector import MujocoVectorEnv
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
# the MuJoCo model files: gymnasium v5's, or those the D4RL data were recorded with (gym's v2 envs). They differ for
# Walker2d only: v5 gives both feet friction 1.9, the D4RL-era model the right foot 0.9 (the left 1.9).
MODELS = {"v5": {}, "d4rl": {"walker2d": {"xml_file": "walker2d.xml"}}}
DIMS = {"hopper": (11, 3), "halfcheetah": (17, 6), "ant": (27, 8), "walker2d": (17, 6)}
EPISODE_STEPS = 1000
FULL_PHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS.value


class DropInfo(gym.Wrapper):
    """Empty info dicts, so the vector env has nothing to merge per step (no info entry is kept anyway)."""

    def step(self, action):
        obs, reward, terminated, truncated, _ = self.env.step(action)
        return obs, reward, terminated, truncated, {}

    def reset(self, **kwargs):
        return self.env.reset(**kwargs)[0], {}


def make_gym_env(task: str, model: str = "v5", **kwargs) -> gym.Env:
    """The gymnasium env of ``task`` with its :data:`GYM_KWARGS`, on the model file ``model`` names
    (:data:`MODELS`)."""
    if model not in MODELS:
        raise ConfigError(f"task.mujoco_model: '{model}' unknown; known: {', '.join(MODELS)}")
    return gym.make(GYM_IDS[task], **GYM_KWARGS.get(task, {}), **MODELS[model].get(task, {}), **kwargs)


def make_mujoco_env(task: str, num_envs: int = 1, seed: int = 0,
                    vector_env: Callable[[list[Callable[[], gym.Env]]], gym.vector.VectorEnv] = MujocoVectorEnv,
                    model: str = "v5") -> EnvBase:
    """``num_envs`` seeded episodes of ``task`` (one of :data:`GYM_IDS`, on model file ``model``) with the envs'
    own termination.

    ``vector_env`` batches the sub-envs' constructors; gymnasium's own ``SyncVectorEnv`` in same-step autoreset
    mode gives the same rows, slower (the reference of the tests and the benchmark)."""
    if task not in GYM_IDS:
        raise ConfigError(f"mujoco task '{task}' unknown; known: {', '.join(GYM_IDS)}")
    if num_envs < 1:
        raise ConfigError(f"num_envs must be >= 1, got {num_envs}")
    from torchrl.envs import GymWrapper

    vector = vector_env([lambda: DropInfo(make_gym_env(task, model, max_episode_steps=EPISODE_STEPS))
                         for _ in range(num_envs)])
    env = GymWrapper(vector)
    env.set_seed(seed)
    return TransformedEnv(env, DoubleToFloat()).append_transform(SelectTransform("observation"))


class MujocoOracle:
    """The simulator's own next observation from any observation: ``(obs, action) -> next_obs``.

    The v5 observations hold ``qpos`` without the torso's x (and, for Ant, y) position, then ``qvel``; the
    omitted positions do not change the dynamics, so setting the simulator to ``(0, obs)`` and stepping it
    gives the true next observation. Hopper and Walker2d clip the observed velocities to ±10: a row with a
    velocity at the clip does not determine the state, and its next observation is NaN (unknown), as is that
    of a row with a non-finite value. All rows go through MuJoCo's C loop at once (``mujoco.rollout``, the
    env's ``frame_skip`` steps at constant control), each from a fresh ``MjData``: the constraint solver starts
    cold, so a row's truth does not depend on the rows before it. The result equals gymnasium's ``step`` after
    ``set_state`` with a zeroed ``qacc_warmstart``. No gradients; used for oracle label errors and the label
    certificates' finite differences, where the learned model is checked against the truth.
    """

    VELOCITY_CLIP = {"hopper": 10.0, "walker2d": 10.0}

    def __init__(self, task: str, threads: int = 1, model: str = "v5") -> None:
        if task not in GYM_IDS:
            raise ConfigError(f"mujoco task '{task}' unknown; known: {', '.join(GYM_IDS)}")
        if threads < 1:
            raise ConfigError(f"threads must be >= 1, got {threads}")
        env = make_gym_env(task, model).unwrapped
        structure = env.observation_structure
        if structure.get("cfrc_ext", 0):
            raise ConfigError(f"the {task} oracle cannot form contact forces: keep include_cfrc_ext_in_observation=False")
        self.model, self.frame_skip = env.model, env.frame_skip
        self.hidden, self._split = structure["skipped_qpos"], structure["qpos"]
        self.obs_dim = self._split + structure["qvel"]
        self.velocity_clip = self.VELOCITY_CLIP.get(task)
        self.data = [mujoco.MjData(self.model) for _ in range(threads)]
        # where the observed positions and the velocities sit in a full physics state (time, qpos, qvel, ...)
        qpos = mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_TIME.value)
        qvel = qpos + self.model.nq
        self._seen_qpos, self._qvel = slice(qpos + self.hidden, qvel), slice(qvel, qvel + self.model.nv)
        self._template = np.empty(mujoco.mj_stateSize(self.model, FULL_PHYSICS))
        mujoco.mj_getState(self.model, self.data[0], self._template, FULL_PHYSICS)
        self._template[qpos:qpos + self.hidden] = 0.0

    def __call__(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        obs = observation.detach().double().cpu().numpy().reshape(-1, observation.shape[-1])
        act = action.detach().double().cpu().numpy().reshape(-1, action.shape[-1])
        determined = np.isfinite(obs).all(1) & np.isfinite(act).all(1)
        if self.velocity_clip is not None:
            determined &= np.abs(obs[:, self._split:]).max(1) < self.velocity_clip - 1e-6
        out = np.full((obs.shape[0], self.obs_dim), np.nan, dtype=np.float32)
        if determined.any():
            out[determined] = self._step(obs[determined], act[determined])
        return torch.from_numpy(out).reshape(*observation.shape[:-1], self.obs_dim)

    def _step(self, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
        """Next observations of determined rows: ``frame_skip`` MuJoCo steps from ``(0, obs)`` under ``act``."""
        initial = np.tile(self._template, (obs.shape[0], 1))
        initial[:, self._seen_qpos], initial[:, self._qvel] = obs[:, :self._split], obs[:, self._split:]
        state, _ = mujoco.rollout.rollout(self.model, self.data, initial, act[:, None, :], nstep=self.frame_skip)
        velocity = state[:, -1, self._qvel]
        if self.velocity_clip is not None:
            velocity = np.clip(velocity, -self.velocity_clip, self.velocity_clip)
        return np.concatenate((state[:, -1, self._seen_qpos], velocity), axis=1)
