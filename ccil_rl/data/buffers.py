"""Replay buffers for expert and generated transitions, and their mixing for CCIL."""
from __future__ import annotations

from typing import Sequence

from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import LazyTensorStorage, OfflineToOnlineReplayBuffer, RandomSampler, ReplayBuffer
from torchrl.envs import Transform

BC_KEYS = ("observation", "action")
DYNAMICS_KEYS = ("observation", "action", ("next", "observation"))


def make_buffer(
    data: TensorDictBase, *, keys: Sequence[NestedKey] = BC_KEYS, transform: Transform | None = None
) -> ReplayBuffer:
    """A plain ``ReplayBuffer`` over a ``LazyTensorStorage`` holding ``keys`` of ``data``.

    A plain ``ReplayBuffer`` (not ``TensorDictReplayBuffer``) adds no ``index`` key, so samples from an
    expert and a generated buffer share their keys and can be concatenated.
    """
    buffer = ReplayBuffer(storage=LazyTensorStorage(max(1, data.shape[0])), sampler=RandomSampler())
    buffer.extend(data.select(*keys).contiguous())
    if transform is not None:
        buffer.append_transform(transform)
    return buffer


def make_mixed_buffer(
    expert: ReplayBuffer, generated: TensorDictBase, *, expert_fraction: float | None
) -> OfflineToOnlineReplayBuffer:
    """Expert and generated data mixed at an exact per-batch ratio.

    ``expert_fraction`` is the share of every batch drawn from the expert buffer; None mixes in
    proportion to the two sizes (the paper's plain union of the datasets).
    """
    if expert_fraction is None:
        expert_fraction = len(expert) / (len(expert) + generated.shape[0])
    expert_fraction = min(max(expert_fraction, 1e-6), 1 - 1e-6)
    mixed = OfflineToOnlineReplayBuffer(
        expert, online_capacity=max(1, generated.shape[0]), offline_fraction=expert_fraction
    )
    mixed.extend(generated.select(*BC_KEYS).contiguous())
    return mixed
