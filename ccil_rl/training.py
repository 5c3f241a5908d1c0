"""Offline training through ``torchrl.trainers.Trainer``: a collector stand-in, buffer sampling, hooks.

The Trainer iterates a collector; offline, :class:`OfflineIterator` yields empty batches and the
``process_optim_batch`` hook draws the real batch from a replay buffer. One Trainer "frame" is one
outer iteration of ``steps_per_iteration`` optimiser steps, so the progress bar, ``log_interval`` and
the checkpoint interval are counted in iterations.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Protocol

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.checkpoint import Checkpoint
from torchrl.objectives import LossModule
from torchrl.record.loggers import Logger
from torchrl.trainers import DefaultOptimizationStepper, Trainer


STEPS_PER_ITERATION = 100  # optimiser steps per Trainer iteration (the progress-bar unit)


class SampleSource(Protocol):
    def sample(self, batch_size: int | None = None) -> TensorDictBase: ...


class OfflineIterator:
    """Collector stand-in for offline training: ``n_iterations`` empty batches."""

    init_random_frames = 0

    def __init__(self, n_iterations: int) -> None:
        self.n_iterations = n_iterations

    def __iter__(self):
        return (TensorDict(batch_size=[1]) for _ in range(self.n_iterations))

    def shutdown(self) -> None:
        pass

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state_dict: dict) -> None:
        pass


class BufferSampler:
    """``process_optim_batch`` hook: ignore the collector's batch and sample from a buffer.

    After ``total_steps`` samples it raises ``StopIteration``, which ends the Trainer's inner loop, so
    exactly ``total_steps`` optimiser steps run whatever the iteration size.
    """

    def __init__(self, buffer: SampleSource, batch_size: int, total_steps: int) -> None:
        self.buffer, self.batch_size = buffer, batch_size
        self.remaining = total_steps

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        if self.remaining <= 0:
            raise StopIteration
        self.remaining -= 1
        return self.buffer.sample(self.batch_size)


class PeriodicLog:
    """``post_steps_log`` hook calling ``fn() -> dict`` every ``interval`` iterations (and at the last one)."""

    def __init__(self, fn: Callable[[], dict], interval: int, total: int, log_pbar: bool = True) -> None:
        self.fn, self.interval, self.total, self.log_pbar = fn, max(1, interval), total, log_pbar
        self.count = 0

    def __call__(self, batch: TensorDictBase) -> dict | None:
        self.count += 1
        if self.count % self.interval and self.count != self.total:
            return None
        out = dict(self.fn())
        out["log_pbar"] = self.log_pbar
        return out


def make_offline_trainer(
    loss_module: LossModule,
    buffer: SampleSource,
    *,
    optim_steps: int,
    batch_size: int,
    lr: float = 1e-3,
    weight_decay: float = 0.0,
    steps_per_iteration: int = STEPS_PER_ITERATION,
    logger: Logger | None = None,
    progress_bar: bool = True,
    post_optim: Callable[[], None] | None = None,
    evaluation: Callable[[], dict] | None = None,
    evaluation_interval: int = 10,
    checkpoint_dir: str | Path | None = None,
    checkpoint_interval: int = 50,
) -> Trainer:
    """A :class:`~torchrl.trainers.Trainer` that runs ``optim_steps`` Adam steps on batches from ``buffer``.

    Args:
        post_optim: called after every optimiser step (e.g. the spectral-norm projection).
        evaluation: called every ``evaluation_interval`` iterations; its dict is logged.
        checkpoint_dir: where the Trainer writes its checkpoint (``torchrl.checkpoint`` format).
    """
    if optim_steps < 1:
        raise ValueError(f"optim_steps must be at least 1, got {optim_steps}")
    steps_per_iteration = max(1, min(steps_per_iteration, optim_steps))
    n_iterations = math.ceil(optim_steps / steps_per_iteration)
    optimizer = torch.optim.Adam(loss_module.parameters(), lr=lr, weight_decay=weight_decay)
    kwargs = {}
    if checkpoint_dir is not None:
        kwargs = dict(
            checkpoint=Checkpoint(),
            save_trainer_file=Path(checkpoint_dir),
            save_trainer_interval=checkpoint_interval,
        )
    trainer = Trainer(
        collector=OfflineIterator(n_iterations),
        total_frames=n_iterations,
        frame_skip=1,
        optim_steps_per_batch=steps_per_iteration,
        loss_module=loss_module,
        optimizer=optimizer,
        optimization_stepper=DefaultOptimizationStepper(),
        logger=logger,
        progress_bar=progress_bar,
        log_interval=0,  # the Trainer logs when more than log_interval iterations have passed
        **kwargs,
    )
    trainer.register_op("process_optim_batch", BufferSampler(buffer, batch_size, optim_steps))
    if post_optim is not None:
        trainer.register_op("post_optim", post_optim)
    if evaluation is not None:
        trainer.register_op("post_steps_log", PeriodicLog(evaluation, evaluation_interval, n_iterations))
    return trainer
