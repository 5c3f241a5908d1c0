"""BC, NoiseBC and CCIL as data: what each one trains on, in one registry.

The methods share one policy class, one loss and one trainer; they differ only in their replay buffer. Everything
that lists methods — the config's choices, the pipeline's stages, the aggregate's comparisons, the report's
columns — reads :data:`METHODS`, so a new method is one entry here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from tensordict import TensorDictBase
from torchrl.data import ReplayBuffer

from ccil_rl.data.buffers import make_buffer, make_mixed_buffer
from ccil_rl.transforms import StateNoise


@dataclass(frozen=True)
class BufferSettings:
    """What a method's buffer may depend on besides its data."""

    expert_fraction: float | None  # share of each CCIL batch drawn from the expert data; None: by size
    noise_sigma: float  # NoiseBC's noise, in units of the expert data's per-dimension std
    noise_mode: str
    seed: int


@dataclass(frozen=True)
class Method:
    """One imitation method.

    Attributes:
        name: the key in configs and results (``bc``).
        display: the name tables and plots show (``BC``).
        needs_labels: whether it trains on corrective labels (then the pipeline trains dynamics and labels).
        make_buffer: ``(expert, accepted labels or None, settings) -> (buffer, generators)``: the replay buffer
            it samples from, and the random generators inside it (checkpointed with the trainer).
    """

    name: str
    display: str
    needs_labels: bool
    make_buffer: Callable[[TensorDictBase, TensorDictBase | None, BufferSettings], tuple[ReplayBuffer, tuple]]


def _expert_buffer(expert: TensorDictBase, labels: TensorDictBase | None, settings: BufferSettings):
    return make_buffer(expert), ()


def _noisy_expert_buffer(expert: TensorDictBase, labels: TensorDictBase | None, settings: BufferSettings):
    noise = StateNoise(settings.noise_sigma, scale=expert["observation"].std(0), mode=settings.noise_mode,
                       seed=settings.seed)
    return make_buffer(expert, transform=noise), (noise.generator,)


def _expert_and_labels_buffer(expert: TensorDictBase, labels: TensorDictBase | None, settings: BufferSettings):
    buffer = make_buffer(expert)
    if labels is None or labels.shape[0] == 0:
        return buffer, ()
    return make_mixed_buffer(buffer, labels, expert_fraction=settings.expert_fraction), ()


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("bc", "BC", needs_labels=False, make_buffer=_expert_buffer),
        Method("noisebc", "NoiseBC", needs_labels=False, make_buffer=_noisy_expert_buffer),
        Method("ccil", "CCIL", needs_labels=True, make_buffer=_expert_and_labels_buffer),
    )
}
METHOD_NAMES: tuple[str, ...] = tuple(METHODS)


def get_method(name: str) -> Method:
    """The registered method ``name``; a ``ValueError`` naming the known ones otherwise."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; expected one of {METHOD_NAMES}")
    return METHODS[name]


def comparisons(names: list[str]) -> list[tuple[str, str]]:
    """The ``(method, baseline)`` pairs a run reports: every method with labels against every one without."""
    chosen = [get_method(n) for n in names]
    return [(m.name, b.name) for m in chosen if m.needs_labels for b in chosen if not b.needs_labels]


def training_set(
    method: Method, demos: TensorDictBase, labels: TensorDictBase | None, expert_fraction: float | None
) -> tuple[TensorDictBase | None, torch.Tensor | None, float]:
    """The accepted labels ``method`` trains on (None for methods without labels, or when none was accepted),
    each training row's sampling weight (None: uniform over the union) and the training set's size as the
    sampler sees it: ``n_expert + n_labels`` for the plain union, ``n_expert / expert_fraction`` when every
    batch holds that share of expert rows (so an epoch is one pass over the expert data, as the release's
    ``balance`` repeats it)."""
    n_expert = demos.shape[0]
    if not method.needs_labels:
        return None, None, float(n_expert)
    if labels is None:
        raise ValueError(f"{method.name} needs labels")
    accepted = labels[labels["accepted"]]
    n_labels = accepted.shape[0]
    if n_labels == 0:
        return None, None, float(n_expert)
    if expert_fraction is None:
        return accepted, None, float(n_expert + n_labels)
    weights = torch.cat((torch.full((n_expert,), expert_fraction / n_expert),
                         torch.full((n_labels,), (1 - expert_fraction) / n_labels)))
    return accepted, weights, n_expert / expert_fraction
