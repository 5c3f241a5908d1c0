"""Batched, seeded evaluation: all episodes of a seed run in one batched env, one policy call per step."""
from __future__ import annotations

from typing import Callable, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, Transform, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from ccil_rl.transforms import EvalPerturbation


def alive_steps(rollout: TensorDictBase) -> torch.Tensor:
    """``[B, T]`` mask of the steps of a ``[B, T]`` rollout up to and including each row's first done (a row
    continues past it, reset, when rolled out with ``break_when_any_done=False``)."""
    done = rollout.get(("next", "done")).squeeze(-1)
    return torch.cumsum(done.int(), dim=-1) - done.int() == 0


def episode_returns(rollout: TensorDictBase) -> torch.Tensor:
    """Sum of rewards per row of a ``[B, T]`` rollout, counting only steps up to each row's first done."""
    return (rollout.get(("next", "reward")).squeeze(-1) * alive_steps(rollout)).sum(-1)


def perturbed_env(
    make_env: Callable[[int, int], EnvBase],
    episodes: int,
    seed: int,
    *,
    observation_noise: float = 0.0,
    action_noise: float = 0.0,
    transforms: Sequence[Transform] = (),
) -> EnvBase:
    """``make_env(episodes, seed)`` with ``transforms`` appended, then wrapped in :class:`EvalPerturbation`
    when either noise is non-zero (the release's noisy evaluation, seeded by ``seed``)."""
    # a new TransformedEnv over the env's own transforms (cloned: an env ``make_env`` hands out again keeps its own)
    env = TransformedEnv(make_env(episodes, seed), auto_unwrap=True)
    for transform in transforms:
        env.append_transform(transform)
    if observation_noise or action_noise:
        low, high = env.action_spec.space.low[0], env.action_spec.space.high[0]
        env.append_transform(EvalPerturbation(observation_noise, action_noise, action_low=low, action_high=high,
                                              seed=seed))
    return env


@torch.no_grad()
def evaluate_policy(
    make_env: Callable[[int, int], EnvBase],
    policy: TensorDictModuleBase,
    *,
    episodes: int,
    max_steps: int,
    seed: int,
    success_fn: Callable[[TensorDictBase], torch.Tensor] | None = None,
    final_success_fn: Callable[[TensorDictBase], torch.Tensor] | None = None,
    observation_noise: float = 0.0,
    action_noise: float = 0.0,
    transforms: Sequence[Transform] = (),
) -> dict:
    """Run ``episodes`` episodes of ``policy`` in ``make_env(episodes, seed)``; return per-episode figures.

    The env is :func:`perturbed_env`'s: ``transforms`` (e.g. a :class:`~ccil_rl.transforms.StateKick`) act on
    the env's own observations, the perturbation on what the policy then sees and does.
    ``final_success_fn`` adds ``success_at_end`` and ``success_rate_at_end`` (a second, stricter success).
    """
    env = perturbed_env(make_env, episodes, seed, observation_noise=observation_noise, action_noise=action_noise,
                        transforms=transforms)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(max_steps, policy, break_when_any_done=False)
    env.close()
    return episode_figures(rollout, success_fn, final_success_fn)


def episode_figures(
    rollout: TensorDictBase,
    success_fn: Callable[[TensorDictBase], torch.Tensor] | None = None,
    final_success_fn: Callable[[TensorDictBase], torch.Tensor] | None = None,
) -> dict:
    """:func:`evaluate_policy`'s figures of a ``[episodes, T]`` rollout: returns, success and their means."""
    episodes = rollout.shape[0]
    returns = episode_returns(rollout)
    success = success_fn(rollout).float() if success_fn is not None else None
    out = {
        "returns": returns.tolist(),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()) if episodes > 1 else 0.0,
        "success": None if success is None else success.tolist(),
        "success_rate": None if success is None else float(success.mean()),
        "episodes": episodes,
    }
    if final_success_fn is not None:
        at_end = final_success_fn(rollout).float()
        out.update(success_at_end=at_end.tolist(), success_rate_at_end=float(at_end.mean()))
    return out
