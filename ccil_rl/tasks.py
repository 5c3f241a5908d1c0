"""The task registry: every task's env factory, expert, demonstration count, horizon and success metric."""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from ccil_rl.envs import pendulum
from ccil_rl.errors import ConfigError
from ccil_rl.experts.pendulum import make_pendulum_expert


@dataclass(frozen=True)
class TaskSpec:
    """What the pipeline needs to know about a task.

    Attributes:
        make_env: ``make_env(num_envs=1, seed=0)`` -> a batched TorchRL env with ``num_envs`` episodes.
        make_expert: -> the expert policy (``observation`` -> ``action``).
        num_demos: demonstrations used (appendix Table 3).
        horizon: episode length.
        success_fn: ``[B, T]`` rollout -> ``[B]`` bool success per episode (None: no success metric).
        true_dynamics: exact one-step map ``(obs, action) -> next_obs`` where the project owns the
            simulator, else None.
    """

    name: str
    make_env: Callable[..., EnvBase]
    make_expert: Callable[[], TensorDictModuleBase]
    num_demos: int
    horizon: int
    obs_dim: int
    action_dim: int
    action_low: torch.Tensor
    action_high: torch.Tensor
    success_fn: Callable[[TensorDictBase], torch.Tensor] | None
    true_dynamics: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None
    description: str = ""


def _upright_at_end(rollout: TensorDictBase) -> torch.Tensor:
    return pendulum.is_upright(rollout.get(("next", "observation"))[..., -1, :])


def _pendulum_task(name: str, discontinuous: bool, num_demos: int, description: str) -> TaskSpec:
    wall = pendulum.DEFAULT_WALL_ANGLE if discontinuous else None

    def make_env(num_envs: int = 1, seed: int = 0) -> EnvBase:
        return pendulum.make_pendulum_env(num_envs, seed, discontinuous=discontinuous)

    return TaskSpec(
        name=name,
        make_env=make_env,
        make_expert=make_pendulum_expert,
        num_demos=num_demos,
        horizon=pendulum.EPISODE_STEPS,
        obs_dim=3,
        action_dim=1,
        action_low=torch.tensor([-pendulum.MAX_TORQUE]),
        action_high=torch.tensor([pendulum.MAX_TORQUE]),
        success_fn=_upright_at_end,
        true_dynamics=partial(pendulum.pendulum_step, wall_angle=wall),
        description=description,
    )


TASKS: dict[str, TaskSpec] = {
    "pendulum_cont": _pendulum_task("pendulum_cont", False, 50, "pendulum swing-up (appendix D.1)"),
    "pendulum_disc": _pendulum_task(
        "pendulum_disc", True, 500, "pendulum swing-up with a wall at 30° that reverses the velocity"
    ),
}


def get_task(name: str) -> TaskSpec:
    """The spec of ``name``; a :class:`ConfigError` listing the known tasks otherwise."""
    if name not in TASKS:
        raise ConfigError(f"task.name: unknown task '{name}'; known tasks: {', '.join(sorted(TASKS))}")
    return TASKS[name]
