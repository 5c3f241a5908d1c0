"""What the pipeline needs to know about a task (:class:`TaskSpec`); domains build them, ``tasks`` registers them."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase


@dataclass(frozen=True)
class TaskSpec:
    """What the pipeline needs to know about a task.

    Attributes:
        make_env: ``make_env(num_envs=1, seed=0)`` -> a batched TorchRL env with ``num_envs`` episodes.
        make_expert: -> the expert policy (``observation`` -> ``action``); None: the task has no expert (the
            generic ``task=gym`` unless ``task.expert`` names one), so demonstrations come from data.
        num_demos: demonstrations used (appendix Table 3); None: every episode the data hold.
        horizon: episode length.
        success_fn: ``[B, T]`` rollout -> ``[B]`` bool success per episode (None: no success metric).
        final_success_fn: a stricter success reported beside ``success_fn`` (``success_rate_at_end``), e.g.
            MetaWorld's flag at the episode's last step; None: not reported.
        make_blocked_env: ``make_blocked_env(blocks, episodes, seed)`` -> one env of ``blocks × episodes`` rows
            whose every block plays the episodes of ``make_env(episodes, seed)`` (:mod:`ccil_rl.envs.blocks`), for
            evaluations run side by side; None: each evaluation gets its own env.
        successful_demos_only: discard demonstration episodes that fail ``success_fn`` and roll more.
        animate: draws one episode's observations to a file (``video=true``); None: no animation.
        true_dynamics: exact one-step map ``(obs, action) -> next_obs`` where the project owns the
            simulator (torch, differentiable), else None.
        oracle_dynamics: the simulator's next observation where it is reachable but not differentiable
            (MuJoCo reset to the state); used for oracle label errors only. NaN rows: not determined.
        kick_velocity: where a mid-episode impulse goes (:class:`~ccil_rl.transforms.StateKick`): indices of
            velocities in the env's ``state`` entry, or ``"qvel"`` for gymnasium MuJoCo envs.
        observation_low, observation_high: the observation box where the env declares one (generic gymnasium
            tasks; ±inf where unbounded), checked against the demonstrations; None: not declared.
        divergence_reward: the mean reward per step below which an episode counts as diverged
            (:mod:`ccil_rl.bounded_scores`); None: the task declares no divergence.
    """

    name: str
    make_env: Callable[..., EnvBase]
    make_expert: Callable[[], TensorDictModuleBase] | None
    num_demos: int | None
    horizon: int
    obs_dim: int
    action_dim: int
    action_low: torch.Tensor
    action_high: torch.Tensor
    success_fn: Callable[[TensorDictBase], torch.Tensor] | None
    true_dynamics: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None
    description: str = ""
    successful_demos_only: bool = False  # keep only expert episodes that meet success_fn (MetaWorld)
    animate: Callable[[torch.Tensor, Path], Path] | None = None  # observations [T, obs_dim] -> an animation file
    oracle_dynamics: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None
    kick_velocity: tuple[int, ...] | str | None = None
    final_success_fn: Callable[[TensorDictBase], torch.Tensor] | None = None
    make_blocked_env: Callable[[int, int, int], EnvBase] | None = None
    observation_low: torch.Tensor | None = None
    observation_high: torch.Tensor | None = None
    divergence_reward: float | None = None

    def episode_steps(self, cap: int | None = None) -> int:
        """Steps per demonstration and evaluation episode: the horizon, capped by ``cap`` where one is given."""
        return min(self.horizon, cap) if cap else self.horizon
