"""Any gymnasium env as a batched TorchRL env (one row per independent episode), for the generic ``task=gym``.

The env comes from a registered id, an ``EnvSpec`` (a Minari dataset's) or an entry point
(``package.module:function`` returning a ``gymnasium.Env``). Rows are the sub-envs of a ``SyncVectorEnv`` in
same-step autoreset mode, as for the MuJoCo tasks (:mod:`ccil_rl.envs.mujoco`): one batched policy call acts in all
of them, TorchRL writes the true terminal observation into ``("next", "observation")``, and ``set_seed`` seeds
the rows' resets. Observations are float32 and only ``observation`` is kept, plus ``success`` (float32 0/1)
where the task reads a success flag from the env's ``info``.
"""
from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch
from gymnasium.envs.registration import EnvSpec
from torchrl.data import Unbounded
from torchrl.envs import DoubleToFloat, EnvBase, GymWrapper, SelectTransform
from torchrl.envs.gym_like import default_info_dict_reader

from ccil_rl.entry_points import load_entry_point, one_line
from ccil_rl.errors import ConfigError

EnvMaker = Callable[[], gym.Env]


class SuccessInfo(gym.Wrapper):
    """Info dicts reduced to ``{"success": 0/1}`` read from ``info[key]`` (0 where the env leaves it out, as
    many do at reset), or emptied without a key, so the vector env has nothing else to merge per step."""

    def __init__(self, env: gym.Env, key: str | None) -> None:
        super().__init__(env)
        self.key = key

    def _info(self, info: dict) -> dict:
        return {} if self.key is None else {"success": np.float32(bool(info.get(self.key, False)))}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._info(info)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, self._info(info)


def env_maker(*, env_id: str | None = None, env_spec: EnvSpec | None = None, entry_point: str | None = None,
              kwargs: dict[str, Any] | None = None, max_episode_steps: int | None = None,
              field: str = "task.env_id") -> EnvMaker:
    """A function making one env from exactly one of ``env_id``, ``env_spec`` or ``entry_point``, with
    ``kwargs`` and, if given, a time limit of ``max_episode_steps``; ``field`` is the config field the env
    came from, named by the errors (an unknown id, an entry point that does not import or returns no env)."""
    kwargs = dict(kwargs or {})
    limit = {} if max_episode_steps is None else {"max_episode_steps": int(max_episode_steps)}
    if entry_point is not None:
        function = load_entry_point(entry_point, field)

        def make() -> gym.Env:
            try:
                env = function(**kwargs)
            except Exception as err:
                raise ConfigError(f"{field}: '{entry_point}' raised {one_line(err)}") from None
            if not isinstance(env, gym.Env):
                raise ConfigError(f"{field}: '{entry_point}' returned {type(env).__name__}, not a gymnasium.Env")
            return gym.wrappers.TimeLimit(env, limit["max_episode_steps"]) if limit else env

        return make
    target = env_spec if env_spec is not None else env_id

    def make() -> gym.Env:
        try:
            return gym.make(target, **kwargs, **limit)
        except (gym.error.Error, ImportError) as err:  # unknown name, version or namespace; a missing dependency
            raise ConfigError(f"{field}: cannot make gymnasium env '{_name(target)}' ({one_line(err)})") from None
        except TypeError as err:  # an argument the env does not take
            raise ConfigError(f"task.env_kwargs: '{_name(target)}' rejects {kwargs} ({one_line(err)})") from None

    return make


def _name(target: str | EnvSpec) -> str:
    return target.id if isinstance(target, EnvSpec) else str(target)


def episode_limit(env: gym.Env) -> int | None:
    """The env's time limit: its spec's ``max_episode_steps``, else a ``TimeLimit`` among its wrappers."""
    if env.spec is not None and env.spec.max_episode_steps is not None:
        return int(env.spec.max_episode_steps)
    while isinstance(env, gym.Wrapper):
        if isinstance(env, gym.wrappers.TimeLimit):
            return int(env._max_episode_steps)
        env = env.env
    return None


def make_vector_env(make: EnvMaker, num_envs: int = 1, seed: int = 0, *, success_key: str | None = None) -> EnvBase:
    """``num_envs`` seeded episodes of the env ``make`` builds, with its own termination and time limit."""
    if num_envs < 1:
        raise ConfigError(f"num_envs must be >= 1, got {num_envs}")
    vector = gym.vector.SyncVectorEnv([lambda: SuccessInfo(make(), success_key) for _ in range(num_envs)],
                                      autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    env = GymWrapper(vector)
    keep = ["observation"]
    if success_key is not None:
        spec = {"success": Unbounded(shape=(num_envs,), dtype=torch.float32)}
        env.set_info_dict_reader(default_info_dict_reader(["success"], spec=spec))
        keep.append("success")
    env.set_seed(seed)
    # a vector env's wrapper is already a TransformedEnv (TorchRL's terminal-observation swap): append to it
    return env.append_transform(DoubleToFloat()).append_transform(SelectTransform(*keep))
