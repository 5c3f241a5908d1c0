"""Blocked evaluation: many evaluations of one seed — policies, perturbations, kicks — as the blocks of one env.

A :class:`Block` is one call of :func:`~ccil_rl.evaluation.evaluate_policy`: a policy in its own env of
``episodes`` rows seeded ``seed``, perturbed or kicked. :func:`evaluate_blocks` runs them side by side in the
task's blocked env (:mod:`ccil_rl.envs.blocks`), every block with the initial states, noise and kick that its
own env would draw, so each block's figures are that call's. A batched step of the torch simulators costs little
more for 600 rows than for 20, and TorchRL's per-step overhead is paid once per env instead of once per evaluation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import Transform, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from ccil_rl.data.memory import rollout_bytes_per_step
from ccil_rl.evaluation import episode_figures, evaluate_policy
from ccil_rl.task_spec import TaskSpec
from ccil_rl.transforms import EvalPerturbation, StateKick, kick_qvel, kick_state, reset_rows

ROLLOUT_BYTES = 1 << 30  # the most one blocked env's rollout may hold; more blocks are split over several envs


@dataclass(frozen=True)
class Block:
    """One evaluation: ``policy`` under the release's observation and action perturbation of these sizes, and a
    velocity kick of size ``kick`` after step ``kick_at_step`` (0: none)."""

    policy: TensorDictModuleBase
    observation_noise: float = 0.0
    action_noise: float = 0.0
    kick: float = 0.0
    kick_at_step: int = 1


def _rows(blocks: int, episodes: int) -> list[slice]:
    return [slice(b * episodes, (b + 1) * episodes) for b in range(blocks)]


def _resetting(tensordict: TensorDictBase, rows: list[slice]) -> list[bool]:
    """Per block, whether this reset touches it (a reset without a mask touches every block)."""
    touched = reset_rows(tensordict, rows[-1].stop)
    return [bool(touched[r].any()) for r in rows]


class BlockedPolicy(TensorDictModuleBase):
    """Block ``b``'s rows acted on by ``policies[b]``, one call per block on a copy of its rows: the call its
    separate env would make. (A BLAS matrix product's rows can depend on the rows beside them: a policy called once
    on several blocks' rows acts differently, by a rounding error, from the same policy on each block alone.)"""

    def __init__(self, policies: Sequence[TensorDictModuleBase], episodes: int) -> None:
        super().__init__()
        self.policies = list(policies)
        self.rows = _rows(len(self.policies), episodes)
        self.in_keys = sorted({key for policy in self.policies for key in policy.in_keys}, key=str)
        self.out_keys = sorted({key for policy in self.policies for key in policy.out_keys}, key=str)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        outputs = []
        for policy, rows in zip(self.policies, self.rows):
            block = TensorDict(batch_size=[rows.stop - rows.start])
            for key in policy.in_keys:
                block.set(key, tensordict.get(key)[rows].clone())
            block = policy(block)
            outputs.append([block.get(key) for key in self.out_keys])
        for key, values in zip(self.out_keys, zip(*outputs)):
            tensordict.set(key, torch.cat(values))
        return tensordict


class BlockedPerturbation(Transform):
    """:class:`~ccil_rl.transforms.EvalPerturbation` per block: ``perturbations[b]`` (None: none) perturbs block
    ``b``'s rows with its own generator, drawing when its separate env would — every step, and every reset that
    touches one of the block's rows."""

    def __init__(self, perturbations: Sequence[EvalPerturbation | None], episodes: int) -> None:
        super().__init__(in_keys=["observation"], out_keys=["observation"], in_keys_inv=["action"],
                         out_keys_inv=["action"])
        self.rows = _rows(len(perturbations), episodes)
        self.perturbations = list(perturbations)

    def _perturb_observation(self, obs: torch.Tensor, blocks: Sequence[bool]) -> torch.Tensor:
        out = obs.clone()
        for rows, perturbation, touched in zip(self.rows, self.perturbations, blocks):
            if perturbation is not None and touched:
                out[rows] = perturbation._apply_transform(obs[rows])
        return out

    def _apply_transform(self, obs: torch.Tensor) -> torch.Tensor:
        return self._perturb_observation(obs, [True] * len(self.rows))

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        out = action.clone()
        for rows, perturbation in zip(self.rows, self.perturbations):
            if perturbation is not None:
                out[rows] = perturbation._inv_apply_transform(action[rows])
        return out

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        observation = self._perturb_observation(tensordict_reset.get("observation"), _resetting(tensordict, self.rows))
        tensordict_reset.set("observation", observation)
        return tensordict_reset


class BlockedKick(Transform):
    """:class:`~ccil_rl.transforms.StateKick` per block: each row of block ``b`` is kicked by ``magnitudes[b]``
    after the ``at_steps[b]``-th step since its own last reset, from the block's generator seeded ``seed``."""

    def __init__(self, magnitudes: Sequence[float], at_steps: Sequence[int], velocity: Sequence[int] | str,
                 episodes: int, *, seed: int = 0) -> None:
        super().__init__()
        self.rows = _rows(len(magnitudes), episodes)
        self.magnitudes, self.at_steps = [float(m) for m in magnitudes], [int(s) for s in at_steps]
        self.velocity = velocity if isinstance(velocity, str) else list(velocity)
        self.generators = [torch.Generator().manual_seed(seed) for _ in magnitudes]
        self.steps = torch.zeros(len(magnitudes) * episodes, dtype=torch.long)  # per row: steps since its reset

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        self.steps[reset_rows(tensordict, len(self.steps))] = 0
        return tensordict_reset

    def _due(self) -> list[tuple[int, torch.Tensor]]:
        """Per block with a kick, the rows (env-wide indices, in order) whose kick falls on this step."""
        due = []
        for b, (rows, at, size) in enumerate(zip(self.rows, self.at_steps, self.magnitudes)):
            if size != 0:
                hit = torch.nonzero(self.steps[rows] == at).flatten() + rows.start
                if len(hit):
                    due.append((b, hit))
        return due

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        self.steps += 1
        due = self._due()
        if not due:
            return next_tensordict
        if self.velocity == "qvel":
            sub_envs = self.parent.base_env._env.envs
            for b, hit in due:
                kick_qvel([sub_envs[row] for row in hit.tolist()], self.magnitudes[b], self.generators[b])
            return next_tensordict
        state = next_tensordict.get("state").clone()
        for b, hit in due:
            state[hit] = kick_state(state[hit], self.velocity, self.magnitudes[b], self.generators[b])
        next_tensordict.set("state", state)
        return next_tensordict


@torch.no_grad()
def evaluate_blocks(task: TaskSpec, blocks: Sequence[Block], *, episodes: int, max_steps: int, seed: int,
                    final_success: bool = False) -> list[dict]:
    """Per block, the figures :func:`~ccil_rl.evaluation.evaluate_policy` gives that block's evaluation on
    ``task.make_env(episodes, seed)`` (``final_success``: with the task's ``final_success_fn``).

    The blocks share the task's blocked env, or a few of them where one rollout would hold more than
    :data:`ROLLOUT_BYTES`; a task without one (``make_blocked_env`` None), or a lone block, is evaluated apart.
    """
    final_success_fn = task.final_success_fn if final_success else None
    if task.make_blocked_env is None or len(blocks) == 1:
        return [_evaluate_apart(task, block, episodes, max_steps, seed, final_success_fn) for block in blocks]
    probe = task.make_env(1, seed)
    rollout_bytes = len(blocks) * episodes * max_steps * rollout_bytes_per_step(probe)
    probe.close()
    size = math.ceil(len(blocks) / math.ceil(rollout_bytes / ROLLOUT_BYTES))
    figures = []
    for start in range(0, len(blocks), size):
        figures += _evaluate_together(task, blocks[start:start + size], episodes, max_steps, seed, final_success_fn)
    return figures


def _evaluate_apart(task: TaskSpec, block: Block, episodes: int, max_steps: int, seed: int, final_success_fn) -> dict:
    kick = (StateKick(block.kick, block.kick_at_step, task.kick_velocity, seed=seed),) if block.kick else ()
    return evaluate_policy(task.make_env, block.policy, episodes=episodes, max_steps=max_steps, seed=seed,
                           success_fn=task.success_fn, final_success_fn=final_success_fn,
                           observation_noise=block.observation_noise, action_noise=block.action_noise,
                           transforms=kick)


def _evaluate_together(task: TaskSpec, blocks: Sequence[Block], episodes: int, max_steps: int, seed: int,
                       final_success_fn) -> list[dict]:
    env = TransformedEnv(task.make_blocked_env(len(blocks), episodes, seed), auto_unwrap=True)
    if any(block.kick for block in blocks):
        env.append_transform(BlockedKick([b.kick for b in blocks], [b.kick_at_step for b in blocks],
                                         task.kick_velocity, episodes, seed=seed))
    if any(block.observation_noise or block.action_noise for block in blocks):
        low, high = env.action_spec.space.low[0], env.action_spec.space.high[0]
        env.append_transform(BlockedPerturbation(
            [EvalPerturbation(b.observation_noise, b.action_noise, action_low=low, action_high=high, seed=seed)
             if b.observation_noise or b.action_noise else None for b in blocks], episodes))
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(max_steps, BlockedPolicy([b.policy for b in blocks], episodes),
                              break_when_any_done=False)
    env.close()
    return [episode_figures(rollout[rows], task.success_fn, final_success_fn) for rows in _rows(len(blocks), episodes)]
