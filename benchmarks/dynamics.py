"""Cost of one dynamics training step with each continuity option, relative to plain MSE.

Batch 1024, residual MLP 512×512, Adam; obs/action dims 11/3 (Hopper), 39/4 (MetaWorld), 27/8 (Ant).
Options as the command line's ``dynamics=<name>`` configures them (``conf/dynamics/continuity/<name>.yaml``),
built by the pipeline's ``make_dynamics_training``. The spectral option includes its projection.

``python benchmarks/dynamics.py [--steps 30]``
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig
from tensordict import TensorDict

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import case, emit  # noqa: E402

from ccil_rl.config import register_configs  # noqa: E402
from ccil_rl.run.factories import make_dynamics_training  # noqa: E402

CONF = Path(__file__).resolve().parents[1] / "conf"


def option_config(name: str) -> DictConfig:
    """The dynamics config of ``dynamics/continuity=<name>`` with a 512×512 network."""
    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=[f"dynamics/continuity={name}", "dynamics.hidden=[512,512]",
                                            "dynamics.activation=relu"]).dynamics


def step_time(obs_dim: int, act_dim: int, option: str, steps: int, batch: int = 1024) -> float:
    cfg = option_config(option)
    torch.manual_seed(0)
    td = TensorDict({"observation": torch.randn(batch, obs_dim), "action": torch.randn(batch, act_dim),
                     ("next", "observation"): torch.randn(batch, obs_dim)}, [batch])
    _, loss, projection = make_dynamics_training(td, cfg)
    optim = torch.optim.Adam(loss.parameters(), 1e-3)
    import time

    times = []
    for i in range(steps + 5):
        start = time.perf_counter()
        out = loss(td)
        sum(v for k, v in out.items() if k.startswith("loss_")).backward()
        optim.step()
        optim.zero_grad()
        if projection is not None:
            projection()
        if i >= 5:
            times.append(time.perf_counter() - start)
    times.sort()
    return sum(times[: max(1, len(times) // 2)]) / max(1, len(times) // 2)  # mean of the faster half


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30)
    args = parser.parse_args()
    cases = []
    for obs_dim, act_dim in ((11, 3), (39, 4), (27, 8)):
        # options interleaved with the reference so machine noise hits both alike
        for option in ("spectral", "sampling", "jacobian", "slack"):
            ref = step_time(obs_dim, act_dim, "none", args.steps)
            ours = step_time(obs_dim, act_dim, option, args.steps)
            cases.append(case(f"{option}_{obs_dim}x{act_dim}", 1000 * ours, 1000 * ref, "ms/step", higher_is_better=False))
    emit("dynamics", cases, batch=1024, hidden=[512, 512])


if __name__ == "__main__":
    main()
