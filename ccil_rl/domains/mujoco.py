"""The MuJoCo locomotion tasks (gymnasium v5): Hopper, HalfCheetah, Ant, Walker2d with SAC experts.

Demonstration counts follow appendix Table 3. There is no success metric (the paper reports returns); the
truth for oracle label errors comes from MuJoCo itself, reset to each generated state (``MujocoOracle``). ``data=d4rl_paper`` trains on the paper's own D4RL data instead
of demonstrations from our experts (Hopper and Walker2d).
"""
from __future__ import annotations

from functools import partial

import torch
from torchrl.envs import EnvBase

from ccil_rl.envs.blocks import reseeded_blocks
from ccil_rl.envs.mujoco import DIMS, EPISODE_STEPS, GYM_IDS, MujocoOracle, make_mujoco_env
from ccil_rl.experts.sac import load_sac_expert
from ccil_rl.task_spec import TaskSpec

NUM_DEMOS = {"hopper": 25, "halfcheetah": 50, "ant": 10, "walker2d": 20}
DESCRIPTION_NOTES = {
    "ant": "; the observation leaves out the contact forces (27 values, as in the paper's D4RL data)",
}


def _env_factory(task: str, model: str):
    def make_env(num_envs: int = 1, seed: int = 0) -> EnvBase:
        return make_mujoco_env(task, num_envs, seed, model=model)

    return make_env


def _oracle_factory(task: str, model: str):
    """The oracle, built on first use (building a MuJoCo env at import time would slow every import)."""
    oracle: list[MujocoOracle] = []

    def next_state(observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        if not oracle:
            oracle.append(MujocoOracle(task, model=model))
        return oracle[0](observation, action)

    return next_state


def mujoco_task(task: str, model: str = "v5") -> TaskSpec:
    """``task`` on the MuJoCo model file ``model`` names (``task.mujoco_model``: ``v5``, or ``d4rl``, the files the
    paper's D4RL data were recorded with; see :data:`ccil_rl.envs.mujoco.MODELS`), env and oracle alike."""
    obs_dim, action_dim = DIMS[task]
    make_env = _env_factory(task, model)
    return TaskSpec(
        name=task,
        make_env=make_env,
        make_blocked_env=reseeded_blocks(make_env),
        make_expert=partial(load_sac_expert, task),
        num_demos=NUM_DEMOS[task],
        horizon=EPISODE_STEPS,
        obs_dim=obs_dim,
        action_dim=action_dim,
        action_low=-torch.ones(action_dim),
        action_high=torch.ones(action_dim),
        success_fn=None,
        true_dynamics=None,
        oracle_dynamics=_oracle_factory(task, model),
        kick_velocity="qvel",
        description=f"{GYM_IDS[task]} locomotion, SAC expert" + DESCRIPTION_NOTES.get(task, "")
        + (f"; the {model} model files" if model != "v5" else ""),
    )


TASKS: dict[str, TaskSpec] = {task: mujoco_task(task) for task in GYM_IDS}
