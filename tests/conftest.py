"""Shared fixtures: tiny linear systems, small expert demonstration sets, the repository root."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

# The suite runs tiny tensors: one intra-op thread avoids oversubscription when another process holds a
# core (two threads on a contended 2-core machine are several times slower than one).
torch.set_num_threads(1)

REPO_ROOT = Path(__file__).resolve().parents[1]
D4RL_HOPPER = Path("/work/shared/data/d4rl/hopper-expert-v2_25.npz")


@pytest.fixture(scope="session")
def pendulum_smoke_run(tmp_path_factory) -> Path:
    """A finished one-seed ``pendulum_cont`` run directory with its saved policies and dynamics model (read-only:
    tests that change it work on a copy)."""
    run_dir = tmp_path_factory.mktemp("pendulum_smoke") / "run"
    proc = subprocess.run([sys.executable, "-m", "ccil_rl", "task=pendulum_cont", "budget=smoke", "seeds=[0]",
                           "budget.eval_episodes=2", "budget.max_policy_steps=5", "progress=false",
                           "logger.backend=none", "threads=1", f"hydra.run.dir={run_dir}"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return run_dir


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture
def linear_system():
    """``f(s, a) = A s + B a`` (residual), with ``‖A‖₂ ≤ 0.3`` so the fixed-point map is a contraction.

    Returns ``(A, B, f, td)`` where ``td`` holds 256 transitions ``(s, a, s + f(s, a))``.
    """
    g = torch.Generator().manual_seed(1234)
    d, m, n = 3, 2, 256
    A = torch.randn(d, d, generator=g)
    A = 0.3 * A / torch.linalg.matrix_norm(A, ord=2)
    B = 0.5 * torch.randn(d, m, generator=g)

    def f(state, action):
        return state @ A.T + action @ B.T

    s = torch.randn(n, d, generator=g)
    a = torch.randn(n, m, generator=g)
    td = TensorDict(
        {"observation": s, "action": a, "next": {"observation": s + f(s, a)}, "episode": torch.zeros(n, dtype=torch.int64)},
        batch_size=[n],
    )
    return A, B, f, td


def make_transitions(n: int = 512, d: int = 3, m: int = 1, seed: int = 0, scale: float = 1.0) -> TensorDict:
    """Transitions of a fixed small linear residual system, for dynamics-model tests."""
    g = torch.Generator().manual_seed(seed)
    A = 0.2 * torch.randn(d, d, generator=g)
    B = 0.3 * torch.randn(d, m, generator=g)
    s = scale * torch.randn(n, d, generator=g)
    a = torch.randn(n, m, generator=g)
    return TensorDict({"observation": s, "action": a, "next": {"observation": s + s @ A.T + a @ B.T}}, batch_size=[n])


@pytest.fixture(scope="session")
def cont_demos():
    """Three 60-step expert episodes of ``pendulum_cont`` (flat TED)."""
    from ccil_rl.data.demos import collect_demonstrations
    from ccil_rl.tasks import get_task

    task = get_task("pendulum_cont")
    env = task.make_env(3, 0)
    demos = collect_demonstrations(env, task.make_expert(), 3, 60)
    env.close()
    return demos


@pytest.fixture
def demos(cont_demos):
    """A private copy of :func:`cont_demos` that a test may modify."""
    return cont_demos.clone()
