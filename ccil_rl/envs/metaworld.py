"""MetaWorld 3.x single-task (MT1) envs as one batched, seeded TorchRL env.

Row ``i`` of :func:`make_metaworld_env` ``(task, n, seed)`` is its own ``gym.make("Meta-World/MT1", env_name=task,
seed=row_seed(seed, i))``; the rows run in a gymnasium ``SyncVectorEnv`` (autoreset disabled, so TorchRL's
partial resets map onto its ``reset_mask``) wrapped by TorchRL's ``GymWrapper``.

Randomness of MT1 (metaworld 3.1.1): the construction seed draws the env's 50 goal/object configurations
(with ``np.random`` seeded and then restored) and seeds the env's generator, from which
``RandomTaskSelectWrapper`` picks one of the 50 at every reset. Nothing else in a reset is random and
``reset(seed=...)`` is ignored, so seeding happens at construction only (TorchRL's ``set_seed`` reseeds nothing:
it performs one reset, which moves each row's stream on by one configuration). Hence
each row's episode stream is a function of its own seed: rows are independent draws from the task's
configuration distribution, reproducible, and row ``i`` does not depend on how many rows were built
(the 8-row env's episodes are the first 8 of the 100-row env's).

Fixes for the TorchRL wrapping: observations are cast to float32 under an unbounded space (MetaWorld's Box
declares the goal dims 36–38 as ``low = high = 0`` though the goal is non-zero, which fails
``check_env_specs``), and info values are made numpy arrays (TorchRL's info reader needs ``.dtype``; MetaWorld
gives Python floats), which puts MetaWorld's ``success`` flag at ``("next", "success")``.
"""
from __future__ import annotations

import ctypes
import ctypes.util
from collections import OrderedDict
from functools import lru_cache, partial
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torchrl.data import Unbounded
from torchrl.envs import GymWrapper
from torchrl.envs.gym_like import default_info_dict_reader

EPISODE_STEPS = 500
OBS_DIM = 39
ACTION_DIM = 4
# the paper's eight MetaWorld tasks (appendix D.1), by their MetaWorld 3.x names
TASK_NAMES = (
    "coffee-pull-v3",
    "coffee-push-v3",
    "button-press-topdown-v3",
    "drawer-close-v3",
    "drawer-open-v3",
    "window-close-v3",
    "push-v3",
    "soccer-v3",
)


def row_seed(seed: int, index: int) -> int:
    """The MT1 construction seed of row ``index`` of an env seeded ``seed`` (distinct across both)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


class RelaxedObservation(gym.ObservationWrapper):
    """Float32 observations under an unbounded Box (MetaWorld's own bounds are violated by its goal dims)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        shape = env.observation_space.shape
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape, np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(observation, dtype=np.float32)


def _as_numpy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _as_numpy(v) for k, v in value.items()}
    if isinstance(value, (bool, np.bool_)):
        return np.asarray(value)
    return np.asarray(value, dtype=np.float32)


class InfoToNumpy(gym.Wrapper):
    """Info values as numpy arrays (floats as float32), so TorchRL's info-dict reader can read them."""

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        return observation, _as_numpy(info)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, terminated, truncated, _as_numpy(info)


def _check_task(task: str) -> None:
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    if task not in ALL_V3_ENVIRONMENTS:
        raise ValueError(f"unknown MetaWorld task '{task}'; expected a v3 name such as {', '.join(TASK_NAMES)}")


def _build_row(task: str, seed: int) -> gym.Env:
    import metaworld  # noqa: F401  (registers the Meta-World gymnasium ids)

    env = gym.make("Meta-World/MT1", env_name=task, seed=int(seed), disable_env_checker=True)
    return InfoToNumpy(RelaxedObservation(env))


@lru_cache(maxsize=1)
def _malloc_trim():
    """glibc's ``malloc_trim``, or None off glibc."""
    return getattr(ctypes.CDLL(ctypes.util.find_library("c")), "malloc_trim", None)


def return_freed_heap() -> None:
    """Hand the heap's free pages back to the system. A destroyed row frees about 24 MB in small blocks that glibc
    keeps otherwise, so a process that builds rows on new seeds would hold more memory with every round."""
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


class PooledRow(gym.Wrapper):
    """A built MT1 env lent by :class:`RowPool`: ``close()`` hands it back instead of destroying it."""

    def __init__(self, env: gym.Env, pool: "RowPool", key: tuple[str, int]) -> None:
        super().__init__(env)
        self.key = key
        self.pool = pool
        self.pristine = env.get_wrapper_attr("get_checkpoint")()  # task list and RNG states right after construction
        self.lent = True

    def restore(self) -> None:
        """Back to the state of a freshly constructed env of the same seed (MuJoCo's data is reset at every reset)."""
        self.env.get_wrapper_attr("load_checkpoint")([self.pristine])

    def close(self) -> None:
        if self.lent:
            self.lent = False
            self.pool.give_back(self)


class RowPool:
    """Built MT1 envs kept for reuse, keyed by ``(task, seed)``.

    Building an MT1 env takes about a second (MuJoCo parses the model twice and MT1 resets 50 times to draw
    its configurations), longer than most of an evaluation episode. An env handed back is restored from the
    MetaWorld checkpoint taken right after its construction (its configurations and every RNG state), so it
    plays exactly the episodes a newly built env of that seed would (tested). Each env is lent to one user at
    a time; at most ``capacity`` idle envs are kept (about 24 MB each), the least recently returned go first,
    and the heap they freed is handed back to the system.
    """

    def __init__(self, capacity: int = 128) -> None:
        self.capacity = capacity
        self._idle: OrderedDict[int, PooledRow] = OrderedDict()

    def lend(self, task: str, seed: int) -> PooledRow:
        key = (task, int(seed))
        for ident, row in self._idle.items():
            if row.key == key:
                del self._idle[ident]
                row.restore()
                row.lent = True
                return row
        return PooledRow(_build_row(task, seed), self, key)

    def give_back(self, row: PooledRow) -> None:
        self._idle[id(row)] = row
        if len(self._idle) > self.capacity:
            while len(self._idle) > self.capacity:
                self._idle.popitem(last=False)[1].env.close()
            return_freed_heap()

    def idle(self) -> list[PooledRow]:
        """The envs waiting to be lent again, least recently returned first."""
        return list(self._idle.values())

    def clear(self) -> None:
        """Destroy every idle env."""
        while self._idle:
            self._idle.popitem(last=False)[1].env.close()
        return_freed_heap()

    def __len__(self) -> int:
        return len(self._idle)


ROW_POOL = RowPool()


def make_metaworld_gym_env(task: str, seed: int) -> gym.Env:
    """One MT1 env of ``task`` (e.g. ``"push-v3"``) with the observation and info fixes, seeded ``seed``."""
    _check_task(task)
    return ROW_POOL.lend(task, seed)


def make_metaworld_env(task: str, num_envs: int = 1, seed: int = 0) -> GymWrapper:
    """``num_envs`` MT1 envs of ``task`` as one TorchRL env of batch ``[num_envs]`` with 500-step episodes.

    Keys: ``observation`` (float32, 39), ``action`` (4, in [−1, 1]), ``("next", "reward")`` and
    ``("next", "success")`` (float32 0/1, MetaWorld's success flag of that step). MT1's own time limit sets
    ``truncated`` at step 500; ``terminated`` is never set.
    """
    if num_envs < 1:
        raise ValueError(f"num_envs must be at least 1, got {num_envs}")
    import metaworld  # noqa: F401

    _check_task(task)
    rows = [partial(make_metaworld_gym_env, task, row_seed(seed, i)) for i in range(num_envs)]
    vector = gym.vector.SyncVectorEnv(rows, autoreset_mode=gym.vector.AutoresetMode.DISABLED)
    env = GymWrapper(vector)
    spec = {"success": Unbounded(shape=(num_envs,), dtype=torch.float32)}
    env.set_info_dict_reader(default_info_dict_reader(["success"], spec=spec))
    return env
