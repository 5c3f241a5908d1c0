"""The generic task: a :class:`TaskSpec` read off a gymnasium env's own spaces (``task=gym``).

Dimensions, the action and observation boxes and the episode length come from one probe env; the env is batched
and seeded as the MuJoCo tasks are (:func:`ccil_rl.envs.gym.make_vector_env`). There is no expert, true dynamics
or success metric unless the caller gives them: a success flag read from ``info`` is scored as MetaWorld's is
(set at any step; at the last step beside it). Not in the task registry: each env makes its own spec.
"""
from __future__ import annotations

from functools import partial
from typing import Callable

import gymnasium as gym
import numpy as np
import torch
from tensordict.nn import TensorDictModuleBase

from ccil_rl.domains.metaworld import success_any_step, success_at_end
from ccil_rl.envs.gym import EnvMaker, episode_limit, make_vector_env
from ccil_rl.errors import ConfigError
from ccil_rl.task_spec import TaskSpec

NAME = "gym"


def _box(space: gym.Space, role: str, label: str, field: str) -> gym.spaces.Box:
    if role == "action" and not isinstance(space, gym.spaces.Box):
        raise ConfigError(f"{field}: '{label}' has the action space {space}, not a continuous Box; CCIL needs "
                          "continuous actions (its labels perturb and solve for real-valued actions)")
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise ConfigError(f"{field}: '{label}' has the {role} space {space}; only a flat Box is supported (an entry "
                          "point can wrap the env, e.g. with gymnasium.wrappers.FlattenObservation)")
    return space


def _success_probe(env: gym.Env, key: str, label: str) -> None:
    """Stop unless ``key`` is in the info of a step: a flag the env never reports would read as 0% success."""
    env.reset(seed=0)
    info = env.step(env.action_space.sample())[-1]
    if key not in info:
        raise ConfigError(f"task.success_key: '{key}' is not in the info of a step of '{label}' "
                          f"(its keys: {', '.join(sorted(info)) or 'none'})")


def gym_task(
    make: EnvMaker,
    *,
    label: str,
    field: str = "task.env_id",
    success_key: str | None = None,
    make_expert: Callable[[], TensorDictModuleBase] | None = None,
    true_dynamics: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
) -> TaskSpec:
    """The spec of the env ``make`` builds (``label`` names it, ``field`` is the config field it came from);
    a one-line :class:`ConfigError` for a discrete or non-flat space, unbounded actions or no time limit."""
    env = make()
    try:
        observation = _box(env.observation_space, "observation", label, field)
        action = _box(env.action_space, "action", label, field)
        horizon = episode_limit(env)
        if success_key is not None:
            _success_probe(env, success_key, label)
    finally:
        env.close()
    if not (np.isfinite(action.low).all() and np.isfinite(action.high).all()):
        raise ConfigError(f"{field}: '{label}' has an unbounded action space {action}; CCIL needs a bounded action "
                          "box (the policy's output range and the labels' clipping)")
    if horizon is None:
        raise ConfigError(f"task.max_episode_steps: '{label}' has no time limit; give task.max_episode_steps")
    flagged = success_key is not None
    return TaskSpec(
        name=f"{NAME}:{label}",
        make_env=partial(make_vector_env, make, success_key=success_key),
        make_expert=make_expert,
        num_demos=None,
        horizon=horizon,
        obs_dim=observation.shape[0],
        action_dim=action.shape[0],
        action_low=torch.as_tensor(action.low, dtype=torch.float32),
        action_high=torch.as_tensor(action.high, dtype=torch.float32),
        observation_low=torch.as_tensor(observation.low, dtype=torch.float32),
        observation_high=torch.as_tensor(observation.high, dtype=torch.float32),
        success_fn=success_any_step if flagged else None,
        final_success_fn=success_at_end if flagged else None,
        true_dynamics=true_dynamics,
        description=f"{label} (gymnasium), built from its spaces"
                    + (f", success from info['{success_key}']" if flagged else ""),
    )
