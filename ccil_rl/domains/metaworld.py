"""The paper's eight MetaWorld manipulation tasks (appendix D.1), on MetaWorld 3.x MT1 envs.

Success is MetaWorld's own ``success`` flag: an episode succeeds if the flag is set at any of its steps
(MetaWorld's convention, used as the tasks' ``success_fn``); :func:`success_at_end` gives the stricter
variant, the flag at the episode's last step, reported beside it as ``success_rate_at_end``.
"""
from __future__ import annotations

from functools import partial

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from ccil_rl.envs import metaworld as mw
from ccil_rl.experts.metaworld import make_metaworld_expert
from ccil_rl.task_spec import TaskSpec

NUM_DEMOS = 50  # appendix Table 3


def _success_and_alive(rollout: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
    success = rollout.get(("next", "success")).reshape(rollout.shape) > 0
    done = rollout.get(("next", "done")).reshape(rollout.shape).int()
    # steps up to and including each row's first done: the row's first episode
    alive = torch.cumsum(done, dim=-1) - done == 0
    return success, alive


def success_any_step(rollout: TensorDictBase) -> torch.Tensor:
    """``[B, T]`` rollout -> ``[B]``: the success flag was set at some step of the row's first episode."""
    success, alive = _success_and_alive(rollout)
    return (success & alive).any(-1)


def success_at_end(rollout: TensorDictBase) -> torch.Tensor:
    """``[B, T]`` rollout -> ``[B]``: the success flag is set at the last step of the row's first episode."""
    success, alive = _success_and_alive(rollout)
    last = alive.int().sum(-1) - 1
    return success.gather(-1, last.unsqueeze(-1)).squeeze(-1)


def _metaworld_task(env_name: str) -> TaskSpec:
    name = "metaworld_" + env_name.removesuffix("-v3").replace("-", "_")

    def make_env(num_envs: int = 1, seed: int = 0) -> EnvBase:
        return mw.make_metaworld_env(env_name, num_envs, seed)

    return TaskSpec(
        name=name,
        make_env=make_env,
        make_expert=partial(make_metaworld_expert, env_name),
        num_demos=NUM_DEMOS,
        horizon=mw.EPISODE_STEPS,
        obs_dim=mw.OBS_DIM,
        action_dim=mw.ACTION_DIM,
        action_low=-torch.ones(mw.ACTION_DIM),
        action_high=torch.ones(mw.ACTION_DIM),
        success_fn=success_any_step,
        final_success_fn=success_at_end,
        true_dynamics=None,
        kick_velocity="qvel",
        description=f"MetaWorld {env_name} (MT1), scripted expert, 500-step episodes",
        successful_demos_only=True,
    )


TASKS: dict[str, TaskSpec] = {spec.name: spec for spec in map(_metaworld_task, mw.TASK_NAMES)}
