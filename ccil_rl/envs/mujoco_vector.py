"""A gymnasium vector env of v5 MuJoCo locomotion sub-envs that steps them without their Python per-env layers.

Gymnasium's ``SyncVectorEnv`` spends more time per step in its sub-envs' Python (the wrappers, ``is_healthy``,
``state_vector``, ``_get_obs``, the vector loop) than in MuJoCo itself. :class:`MujocoVectorEnv` is a
``SyncVectorEnv`` in same-step autoreset mode whose ``step`` does per row only what changes the simulator
(``ctrl``, ``mj_step`` for ``frame_skip`` steps, ``mj_rnePostConstraint``, on the sub-env's own ``MjData``, so the
solver's warmstart carries over as in gymnasium) and forms observations, rewards, health and termination for
all rows at once in numpy, with the same float64 (and, for the control cost, the action's float32) operations as
gymnasium's ``step``, so they are bit-identical. (``mujoco.rollout`` would step all rows in one C call, but it
returns no row's final solver warmstart, which the next step starts from.) Resets, seeding, spaces and attribute
access are ``SyncVectorEnv``'s own, through the sub-envs' wrappers; the ``TimeLimit`` wrapper's step counter is
advanced here, so truncation and its reset work as before. Step infos are empty but for the autoreset's
``final_obs`` entries, as with sub-envs whose infos are dropped.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv

from ccil_rl.errors import ConfigError

SUPPORTED = (HopperEnv, Walker2dEnv, HalfCheetahEnv, AntEnv)
VELOCITY_CLIP = 10.0  # Hopper's and Walker2d's observed velocities
# what the batched step reads from the first sub-env, for all: the sub-envs must agree on it
PARAMETERS = ("frame_skip", "dt", "observation_structure", "_forward_reward_weight", "_ctrl_cost_weight",
              "_healthy_reward", "_terminate_when_unhealthy", "_healthy_state_range", "_healthy_z_range",
              "_healthy_angle_range", "_contact_cost_weight", "_contact_force_range", "_main_body")


def _time_limit(env: gym.Env) -> gym.wrappers.TimeLimit:
    """The ``TimeLimit`` wrapper in ``env``'s chain, whose step counter decides truncation."""
    while not isinstance(env, gym.wrappers.TimeLimit):
        if not isinstance(env, gym.Wrapper):
            raise ConfigError("MujocoVectorEnv needs sub-envs with a TimeLimit (make them with max_episode_steps)")
        env = env.env
    return env


def _configuration(env: gym.Env) -> tuple:
    """``env``'s class and the :data:`PARAMETERS` it has."""
    return (type(env), *(getattr(env, name, None) for name in PARAMETERS))


class MujocoVectorEnv(gym.vector.SyncVectorEnv):
    """``SyncVectorEnv(env_fns, autoreset_mode=SAME_STEP)`` of one v5 Hopper, Walker2d, HalfCheetah or Ant
    configuration, with the same observations, rewards, flags and autoresets, stepped in batch."""

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]]) -> None:
        super().__init__(env_fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
        self._limits = [_time_limit(env) for env in self.envs]
        bare = [env.unwrapped for env in self.envs]
        env = bare[0]
        if not isinstance(env, SUPPORTED) or any(_configuration(e) != _configuration(env) for e in bare):
            raise ConfigError(f"MujocoVectorEnv steps sub-envs of one configuration of one of "
                              f"{', '.join(c.__name__ for c in SUPPORTED)}")
        if env.observation_structure.get("cfrc_ext", 0):
            raise ConfigError("MujocoVectorEnv does not form Ant's contact forces: "
                              "set include_cfrc_ext_in_observation=False")
        self._first, self._frame_skip, self._dt = env, env.frame_skip, env.dt
        self._skipped = env.observation_structure["skipped_qpos"]
        self._clip = VELOCITY_CLIP if isinstance(env, (HopperEnv, Walker2dEnv)) else None
        self._body = env.data.body(env._main_body).id if isinstance(env, AntEnv) else None
        self._models, self._data = [e.model for e in bare], [e.data for e in bare]
        # views into each MjData's fixed buffers (resets and kicks write into them in place)
        self._ctrl, self._qpos, self._qvel = ([d.ctrl for d in self._data], [d.qpos for d in self._data],
                                              [d.qvel for d in self._data])
        self._xpos, self._cfrc = [d.xpos for d in self._data], [d.cfrc_ext for d in self._data]

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions of shape {self.action_space.shape} expected, got {actions.shape}")
        if self._limits[0]._elapsed_steps is None:
            raise gym.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        before = self._x()
        for model, data, ctrl, action in zip(self._models, self._data, self._ctrl, actions):
            ctrl[:] = action
            mujoco.mj_step(model, data, self._frame_skip)
            mujoco.mj_rnePostConstraint(model, data)
        for limit in self._limits:
            limit._elapsed_steps += 1
        truncated = np.array([limit._elapsed_steps >= limit._max_episode_steps for limit in self._limits])
        qpos, qvel = np.array(self._qpos), np.array(self._qvel)
        observation = self._observe(qpos, qvel)
        reward, terminated = self._reward((self._x() - before) / self._dt, actions, qpos, qvel)
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(terminated | truncated):  # same-step autoreset, as SyncVectorEnv's
            infos = self._add_info(infos, {"final_obs": observation[i].copy(), "final_info": {}}, i)
            observation[i], info = self.envs[i].reset()
            infos = self._add_info(infos, info, i)
        return observation, reward, terminated, truncated, infos

    def _x(self) -> np.ndarray:
        """The rows' x positions whose change is the forward speed: Ant's main body frame, the others' root joint."""
        if self._body is None:
            return np.array([qpos[0] for qpos in self._qpos])
        return np.array([xpos[self._body, 0] for xpos in self._xpos])

    def _observe(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """The rows' ``_get_obs``: positions without the skipped ones, velocities (clipped for Hopper, Walker2d)."""
        velocity = qvel if self._clip is None else np.clip(qvel, -self._clip, self._clip)
        return np.concatenate((qpos[:, self._skipped:], velocity), axis=1)

    def _reward(self, x_velocity: np.ndarray, actions: np.ndarray, qpos: np.ndarray,
                qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rows' ``_get_rew`` and ``terminated``, term by term in gymnasium's order and dtypes."""
        env = self._first
        ctrl_cost = env._ctrl_cost_weight * np.sum(np.square(actions), axis=1)  # in the action's dtype, as gymnasium
        forward = env._forward_reward_weight * x_velocity
        if isinstance(env, HalfCheetahEnv):
            return forward - ctrl_cost, np.zeros(self.num_envs, dtype=np.bool_)
        healthy = self._healthy(qpos, qvel)
        rewards = forward + healthy * env._healthy_reward
        if isinstance(env, AntEnv):
            low, high = env._contact_force_range
            forces = np.clip(np.array(self._cfrc).reshape(self.num_envs, -1), low, high)  # all bodies' cfrc_ext
            reward = rewards - (ctrl_cost + env._contact_cost_weight * np.sum(np.square(forces), axis=1))
        else:
            reward = rewards - ctrl_cost
        return reward, ~healthy & env._terminate_when_unhealthy

    def _healthy(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """The rows' ``is_healthy``."""
        env = self._first
        if isinstance(env, AntEnv):
            min_z, max_z = env._healthy_z_range
            finite = np.isfinite(qpos).all(1) & np.isfinite(qvel).all(1)
            return finite & (min_z <= qpos[:, 2]) & (qpos[:, 2] <= max_z)
        (min_z, max_z), (min_angle, max_angle) = env._healthy_z_range, env._healthy_angle_range
        z, angle = qpos[:, 1], qpos[:, 2]
        healthy = (min_z < z) & (z < max_z) & (min_angle < angle) & (angle < max_angle)
        if isinstance(env, HopperEnv):
            min_state, max_state = env._healthy_state_range
            state = np.concatenate((qpos[:, 2:], qvel), axis=1)
            healthy &= ((min_state < state) & (state < max_state)).all(1)
        return healthy
