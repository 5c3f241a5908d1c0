"""The F1TENTH racing task (appendix D): LiDAR racing on the ``ccil_loop`` track from one demonstration.

Success is an episode that runs its 800 steps without a crash; the paper's score is the return divided by
the expert's. ``true_dynamics`` is None: the 62-value observation (speed, scan, collision flag) is not a
state, so no exact one-step map exists in observation space; the exact map of the vehicle state is
:meth:`ccil_rl.envs.f1tenth.F1TenthEnv.true_dynamics`.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from ccil_rl.envs import f1tenth
from ccil_rl.envs.blocks import replayed_blocks
from ccil_rl.experts.f1tenth import make_f1tenth_expert
from ccil_rl.task_spec import TaskSpec


def no_crash(rollout: TensorDictBase) -> torch.Tensor:
    """``[B, T]`` rollout -> ``[B]``: the first episode of each row ended without a collision."""
    done = rollout.get(("next", "done")).squeeze(-1)
    terminated = rollout.get(("next", "terminated")).squeeze(-1)
    first_done = torch.cumsum(done.int(), dim=-1) - done.int() == 0
    return ~(terminated & first_done).any(-1)


def _make_env(num_envs: int = 1, seed: int = 0) -> EnvBase:
    return f1tenth.make_f1tenth_env(num_envs, seed)


TASKS: dict[str, TaskSpec] = {
    "f1tenth": TaskSpec(
        name="f1tenth",
        make_env=_make_env,
        make_blocked_env=replayed_blocks(_make_env),
        make_expert=make_f1tenth_expert,
        num_demos=1,
        horizon=f1tenth.EPISODE_STEPS,
        obs_dim=f1tenth.OBS_DIM,
        action_dim=2,
        action_low=torch.tensor([f1tenth.STEER_MIN, f1tenth.V_MIN]),
        action_high=torch.tensor([f1tenth.STEER_MAX, f1tenth.V_MAX]),
        success_fn=no_crash,
        true_dynamics=None,
        kick_velocity=(3,),  # speed
        description=f"F1TENTH LiDAR racing on the {f1tenth.DEFAULT_TRACK} track, one pure-pursuit demonstration",
    ),
}
