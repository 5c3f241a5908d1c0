"""Offline training through ``torchrl.trainers.Trainer``: a collector stand-in, buffer sampling, hooks.

The Trainer iterates a collector; offline, :class:`OfflineIterator` yields empty batches and the
``process_optim_batch`` hook draws the real batch from a replay buffer. One Trainer "frame" is one
outer iteration of ``steps_per_iteration`` optimiser steps, so the progress bar, ``log_interval`` and
the checkpoint interval are counted in iterations.

With a ``checkpoint_dir`` the Trainer saves itself (model, optimiser, the hooks' counters, the RNG
states) every few iterations and at the end, and a new Trainer built on the same directory continues from
there: a killed run resumes and draws exactly the batches an uninterrupted one would have drawn.
"""
from __future__ import annotations

import math
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Protocol

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.checkpoint import Checkpoint
from torchrl.objectives import LossModule
from torchrl.record.loggers import Logger
from torchrl.trainers import DefaultOptimizationStepper, Trainer

from ccil_rl.artifacts import GeneratorStates
from ccil_rl.errors import TrainingError


STEPS_PER_ITERATION = 100  # optimiser steps per Trainer iteration (the progress-bar unit)


def flush_denormals() -> bool:
    """Make this thread treat subnormal floats as zero (FTZ/DAZ); return whether the CPU supports it.

    Weight decay shrinks the weights of dead ReLU units geometrically, through the subnormal range, where x86
    arithmetic is about ten times slower. Without flushing, a 512x512 dynamics model's epochs grow 5-10x slower
    as training goes on (3.5% of a Walker2d model's hidden weights were subnormal after 6,400 steps); with it they
    keep their initial pace. Values below 1.2e-38 become 0, far below any figure the pipeline reports.
    The setting belongs to the calling thread (threads it starts later inherit it); :func:`subnormals_flushed`
    scopes it to a block.
    """
    return torch.set_flush_denormal(True)


def denormals_flushed() -> bool:
    """Whether subnormal floats are treated as zero in this thread right now."""
    return (torch.tensor([1e-40]) * 1.0).item() == 0.0


@contextmanager
def subnormals_flushed() -> Iterator[bool]:
    """:func:`flush_denormals` for the duration of a block (yielding whether it took), then the previous setting."""
    previous = denormals_flushed()
    try:
        yield flush_denormals()
    finally:
        torch.set_flush_denormal(previous)


class SampleSource(Protocol):
    def sample(self, batch_size: int | None = None) -> TensorDictBase: ...


class OfflineIterator:
    """Collector stand-in for offline training: ``n_iterations`` empty batches, fewer after a resume."""

    init_random_frames = 0

    def __init__(self, n_iterations: int) -> None:
        self.n_iterations = n_iterations
        self.done = 0

    def __iter__(self):
        while self.done < self.n_iterations:
            self.done += 1
            yield TensorDict(batch_size=[1])

    def shutdown(self) -> None:
        pass

    def update_policy_weights_(self) -> None:
        """Nothing to synchronise: there is no acting policy (the Trainer calls this after a resume)."""

    def state_dict(self) -> dict:
        return {"done": self.done}

    def load_state_dict(self, state_dict: dict) -> None:
        self.done = int(state_dict["done"])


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

    def state_dict(self) -> dict:
        return {"remaining": self.remaining}

    def load_state_dict(self, state_dict: dict) -> None:
        self.remaining = int(state_dict["remaining"])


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

    def state_dict(self) -> dict:
        return {"count": self.count}

    def load_state_dict(self, state_dict: dict) -> None:
        self.count = int(state_dict["count"])


class GuardedOptimizationStepper(DefaultOptimizationStepper):
    """One Adam step on the sum of the ``loss*`` entries, refusing a non-finite loss.

    A NaN or infinite loss would silently poison the weights; here it stops training with a one-line
    :class:`~ccil_rl.errors.TrainingError` naming the stage, the step and the loss terms.
    """

    def __init__(self, stage: str) -> None:
        super().__init__()
        self.stage = stage

    def step(self, trainer: Trainer, sub_batch: TensorDictBase) -> TensorDictBase:
        losses = trainer.compute_loss(sub_batch)
        terms = {key: value for key, value in losses.items() if key.startswith("loss")}
        loss = sum(terms.values())
        if not torch.isfinite(loss):
            values = ", ".join(f"{key}={float(value.detach()):.3g}" for key, value in terms.items())
            raise TrainingError(
                f"{self.stage}: non-finite loss at optimiser step {trainer._optim_count} ({values}); "
                "lower the learning rate or check the data for extreme values"
            )
        loss.backward()
        grad_norm = self._compute_and_clip_grad_norm(trainer.optimizer, trainer.clip_grad_norm, trainer.clip_norm)
        losses["grad_norm"] = torch.tensor(grad_norm)
        trainer.optimizer.step()
        trainer.optimizer.zero_grad()
        return losses.detach()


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
    checkpoint_interval: int = 10,
    generators: tuple[torch.Generator, ...] = (),
    stage: str = "training",
) -> Trainer:
    """A :class:`~torchrl.trainers.Trainer` that runs ``optim_steps`` Adam steps on batches from ``buffer``.

    Args:
        post_optim: called after every optimiser step (e.g. the spectral-norm projection).
        evaluation: called every ``evaluation_interval`` iterations; its dict is logged.
        checkpoint_dir: where the Trainer writes its checkpoint (``torchrl.checkpoint`` format) every
            ``checkpoint_interval`` iterations and at the end; an existing checkpoint there is resumed.
        generators: random generators used by the buffer's transforms, checkpointed with the global RNG.
        stage: the name error messages use (e.g. "dynamics training").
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
        optimization_stepper=GuardedOptimizationStepper(stage),
        logger=logger,
        progress_bar=progress_bar,
        log_interval=0,  # the Trainer logs when more than log_interval iterations have passed
        **kwargs,
    )
    sampler = BufferSampler(buffer, batch_size, optim_steps)
    trainer.register_op("process_optim_batch", sampler)
    trainer.register_module("sampler", sampler)
    if generators:
        trainer.register_module("generators", GeneratorStates(generators))
    if post_optim is not None:
        trainer.register_op("post_optim", post_optim)
    if evaluation is not None:
        probe = PeriodicLog(evaluation, evaluation_interval, n_iterations)
        trainer.register_op("post_steps_log", probe)
        trainer.register_module("evaluation_probe", probe)
    if checkpoint_dir is not None and Checkpoint.is_checkpoint(Path(checkpoint_dir)):
        trainer.load_from_file(Path(checkpoint_dir))
        if progress_bar:
            done = optim_steps - sampler.remaining
            print(f"{stage}: resuming at optimiser step {done}/{optim_steps} from {checkpoint_dir}", file=sys.stderr)
    return trainer
