"""The pendulum tasks (appendix D.1): continuous swing-up and swing-up against a wall."""
from __future__ import annotations

from functools import partial

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from ccil_rl.envs import pendulum
from ccil_rl.envs.blocks import replayed_blocks
from ccil_rl.experts.pendulum import make_pendulum_expert
from ccil_rl.task_spec import TaskSpec
from ccil_rl.video import animate_pendulum


def _upright_at_end(rollout: TensorDictBase) -> torch.Tensor:
    return pendulum.is_upright(rollout.get(("next", "observation"))[..., -1, :])


def _pendulum_task(name: str, discontinuous: bool, num_demos: int, description: str) -> TaskSpec:
    wall = pendulum.DEFAULT_WALL_ANGLE if discontinuous else None

    def make_env(num_envs: int = 1, seed: int = 0) -> EnvBase:
        return pendulum.make_pendulum_env(num_envs, seed, discontinuous=discontinuous)

    return TaskSpec(
        name=name,
        make_env=make_env,
        make_blocked_env=replayed_blocks(make_env),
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
        animate=animate_pendulum,
        kick_velocity=(2,),  # θ̇
    )


TASKS: dict[str, TaskSpec] = {
    "pendulum_cont": _pendulum_task("pendulum_cont", False, 50, "pendulum swing-up (appendix D.1)"),
    "pendulum_disc": _pendulum_task(
        "pendulum_disc", True, 500, "pendulum swing-up with a wall at 30° that reverses the velocity"
    ),
}
