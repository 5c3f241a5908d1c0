"""Dynamics training speed late in training, with and without flushing subnormal floats.

Weight decay shrinks the weights of dead ReLU units geometrically, into the subnormal range (below 1.2e-38),
where x86 arithmetic is about ten times slower; a long dynamics training then slows down as it goes. This
trains the dynamics model of ``task=walker2d`` (spectral, 512x512, batch 512, Adam with the config's learning
rate and weight decay) on its 20 demonstrations (``--data expert``: our SAC expert's, as the pipeline collects
them; ``--data d4rl_paper``: the shipped D4RL ones) through the pipeline's own Trainer, twice from the same
seed: once as torch does by default (the reference) and once after :func:`ccil_rl.training.flush_denormals`.
It records the mean step time of every block of 100 steps and the share of subnormal hidden weights at the end.

``python benchmarks/denormals.py [--steps 6000] [--data expert|d4rl_paper]``
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import case, emit  # noqa: E402

from ccil_rl.config import register_configs  # noqa: E402
from ccil_rl.data.buffers import DYNAMICS_KEYS, make_buffer  # noqa: E402
from ccil_rl.data.demos import split_episodes  # noqa: E402
from ccil_rl.run.factories import make_dynamics_training  # noqa: E402
from ccil_rl.run.stages import prepare_demonstrations  # noqa: E402
from ccil_rl.tasks import get_task  # noqa: E402
from ccil_rl.training import flush_denormals, make_offline_trainer  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BLOCK = 100


def subnormal_share(model: torch.nn.Module) -> float:
    """Share of the square (hidden) weight matrices' entries that are subnormal."""
    weights = [m.weight.detach().flatten() for m in model.modules()
               if isinstance(m, torch.nn.Linear) and m.in_features == m.out_features]
    w = torch.cat(weights)
    return float(((w != 0) & (w.abs() < torch.finfo(torch.float32).tiny)).float().mean())


class BlockTimer:
    """A ``post_optim`` hook: the spectral projection (if any), then the mean step time of every ``BLOCK`` steps."""

    def __init__(self, projection) -> None:
        self.projection = projection
        self.steps = 0
        self.start = time.perf_counter()
        self.times: list[float] = []

    def __call__(self) -> None:
        if self.projection is not None:
            self.projection()
        self.steps += 1
        if self.steps % BLOCK == 0:
            now = time.perf_counter()
            self.times.append((now - self.start) / BLOCK)
            self.start = now


def block_times(train, dcfg, steps: int, seed: int) -> tuple[list[float], float]:
    """Mean seconds per step of each block of ``BLOCK`` steps of the pipeline's Trainer, and the final subnormal share."""
    torch.manual_seed(seed)
    model, loss, projection = make_dynamics_training(train, dcfg)
    timer = BlockTimer(projection)
    make_offline_trainer(loss, make_buffer(train, keys=DYNAMICS_KEYS), optim_steps=steps, batch_size=dcfg.batch_size,
                         lr=dcfg.lr, weight_decay=dcfg.weight_decay, progress_bar=False, post_optim=timer).train()
    return timer.times, subnormal_share(model)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data", choices=("expert", "d4rl_paper"), default="expert")
    args = parser.parse_args()
    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["task=walker2d", f"data={args.data}", "progress=false"])
    demos = prepare_demonstrations(cfg, get_task(cfg.task.name))
    train, _ = split_episodes(demos, cfg.data.validation_fraction, args.seed)

    torch.set_flush_denormal(False)
    default, default_share = block_times(train, cfg.dynamics, args.steps, args.seed)
    if not flush_denormals():
        raise SystemExit("error: this CPU cannot flush subnormal floats (torch.set_flush_denormal is unsupported)")
    flushed, flushed_share = block_times(train, cfg.dynamics, args.steps, args.seed)

    last = max(1, len(default) // 10)  # the last tenth of training
    mean = lambda xs: sum(xs) / len(xs)  # noqa: E731
    cases = [
        case("last_tenth_flushed", 1000 * mean(flushed[-last:]), 1000 * mean(default[-last:]), "ms/step",
             higher_is_better=False),
        case("last_tenth_vs_first_block_default", 1000 * mean(default[-last:]), 1000 * default[0], "ms/step",
             higher_is_better=False),
        case("last_tenth_vs_first_block_flushed", 1000 * mean(flushed[-last:]), 1000 * flushed[0], "ms/step",
             higher_is_better=False),
    ]
    emit("denormals", cases, task="walker2d", data=args.data, steps=args.steps, transitions=int(train.shape[0]),
         subnormal_share_at_end={"default": default_share, "flushed": flushed_share},
         block_ms={"default": [1000 * t for t in default], "flushed": [1000 * t for t in flushed]})


if __name__ == "__main__":
    main()
