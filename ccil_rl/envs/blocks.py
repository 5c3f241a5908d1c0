"""Blocked envs: one batched env of ``blocks × episodes`` rows in which every block of ``episodes`` rows plays
exactly the episodes of its own ``make_env(episodes, seed)``.

A batched step of the torch simulators costs little more for 600 rows than for 20, and TorchRL's per-step overhead
is paid once per env; so evaluations that differ only in their policy or perturbation run faster in one env,
provided each block keeps the initial states and random streams a separate env would give it. How a task's env
seeds its rows decides how:

- :func:`replayed_blocks` (the project's torch simulators, whose state travels in the TensorDict): one env of
  ``blocks × episodes`` rows whose resets are replaced, block by block, by those of a private
  ``make_env(episodes, seed)``, reset whenever any row of its block is — as a separate env would be;
- :func:`reseeded_blocks` (gymnasium vector envs, whose row ``i`` is seeded ``seed + i``): one env whose
  rows are reseeded so that row ``i`` of every block gets ``seed + i``.

MetaWorld has none: its rows are seeded when built (about a second each) and lent from a pool one per seed, so
every block after the first would build its rows anew. A block's rows match its separate env's bit for bit where
the env computes row by row; a matrix product over the batch can round differently at another batch size (MKL
rounds a product of 1–3 rows differently from a larger one, which f1tenth's single-track model meets in blocks of
3 episodes or fewer).
"""
from __future__ import annotations

from typing import Callable

from tensordict import TensorDictBase
from torchrl.envs import EnvBase, Transform, TransformedEnv

MakeEnv = Callable[[int, int], EnvBase]
MakeBlockedEnv = Callable[[int, int, int], EnvBase]


class ReplayedResets(Transform):
    """Each block's rows reset to what its own env of ``len(rows)`` rows draws.

    ``sources[b]`` is block ``b``'s env (of ``episodes`` rows, seeded as the separate env would be); at every
    reset in which any row of block ``b`` takes part, the source is reset as that separate env would be (with the
    block's slice of the reset mask) and its reset entries replace the block's.
    """

    def __init__(self, sources: list[EnvBase], episodes: int) -> None:
        super().__init__()
        self.sources, self.episodes = sources, episodes

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        mask = tensordict.get("_reset", None)
        for b, source in enumerate(self.sources):
            rows = slice(b * self.episodes, (b + 1) * self.episodes)
            if mask is None or bool(mask[rows].any()):
                tensordict_reset[rows] = source._reset(tensordict[rows])
        return tensordict_reset


def replayed_blocks(make_env: MakeEnv) -> MakeBlockedEnv:
    """``(blocks, episodes, seed) ->`` a blocked env of ``make_env`` whose every block replays the resets of
    ``make_env(episodes, seed)``: for envs whose whole state is in the TensorDict (the reset entries are the state)."""
    def make_blocked_env(blocks: int, episodes: int, seed: int) -> EnvBase:
        env = TransformedEnv(make_env(blocks * episodes, seed), auto_unwrap=True)
        env.append_transform(ReplayedResets([make_env(episodes, seed).base_env for _ in range(blocks)], episodes))
        return env

    return make_blocked_env


def reseeded_blocks(make_env: MakeEnv) -> MakeBlockedEnv:
    """``(blocks, episodes, seed) ->`` a blocked env of ``make_env``, a TorchRL-wrapped gymnasium vector env
    whose sub-env ``i`` is seeded ``seed + i`` at its first reset: every block's sub-env ``i`` is reseeded
    ``seed + i``, and the env's next reset continues from there as a separate env's does."""
    def make_blocked_env(blocks: int, episodes: int, seed: int) -> EnvBase:
        env = make_env(blocks * episodes, seed)
        env.base_env._env.reset(seed=[seed + i for i in range(episodes)] * blocks)
        return env

    return make_blocked_env
