"""Rollout animations written next to a run's results (``video=true``): one GIF per method and seed.

A task offers ``TaskSpec.animate(observations [T, obs_dim], path)``; the pendulum draws its rod with
matplotlib. Tasks without one stop the run early with a one-line error rather than silently skipping.
"""
from __future__ import annotations

from pathlib import Path

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from ccil_rl.task_spec import TaskSpec


def animate_pendulum(observations: torch.Tensor, path: Path, dt: float = 0.02, every: int = 5) -> Path:
    """The pendulum (θ = 0 hanging down) from ``[sin θ, cos θ, θ̇]`` observations, every ``every``-th step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    sin, cos = observations[::every, 0].tolist(), observations[::every, 1].tolist()
    fig, ax = plt.subplots(figsize=(3, 3))
    ax.set_xlim(-1.2, 1.2), ax.set_ylim(-1.2, 1.2), ax.set_aspect("equal"), ax.axis("off")
    ax.plot([0], [1], marker="*", color="gold", markersize=12)  # the upright goal
    (rod,) = ax.plot([], [], lw=3, color="C0")
    title = ax.set_title("")

    def frame(i: int):
        rod.set_data([0, sin[i]], [0, -cos[i]])
        title.set_text(f"t = {i * every * dt:.1f} s")
        return rod, title

    FuncAnimation(fig, frame, frames=len(sin), blit=False).save(path, writer=PillowWriter(fps=int(1 / (dt * every))))
    plt.close(fig)
    return path


@torch.no_grad()
def record_video(task: TaskSpec, policy: TensorDictModuleBase, path: Path, *, seed: int, steps: int) -> Path:
    """Roll ``policy`` for one seeded episode of ``task`` and animate it to ``path``."""
    if task.animate is None:
        raise ValueError(f"video: task '{task.name}' has no animation")
    env = task.make_env(1, seed)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(steps, policy)
    env.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    return task.animate(rollout.get("observation")[0], path)
