# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Corrective labels, seen on the pendulum's phase plane
#
# Where do corrective labels land, which are rejected, and how wrong are they really? On the pendulum we own
# the simulator, so every label can be checked against the true one-step map. We compare a model trained
# without a continuity constraint and one with the sampling penalty, on the continuous and the walled
# pendulum. Set `CCIL_TUTORIALS_FAST=1` for a quick run.

# %%
import math
import os

import matplotlib.pyplot as plt
import torch

from ccil_rl import (DYNAMICS_KEYS, TASKS, CorrectiveLabeler, DynamicsLoss, ResidualDynamics,
                     collect_demonstrations, make_buffer, make_dynamics_module, make_offline_trainer,
                     oracle_label_error)
from ccil_rl.envs.pendulum import DEFAULT_WALL_ANGLE, angle
from ccil_rl.objectives.continuity import NoContinuity, SamplingPenalty

FAST = os.environ.get("CCIL_TUTORIALS_FAST", "0") == "1"
DEMOS, STEPS = (3, 100) if FAST else (20, 3000)
torch.manual_seed(0)


def phase(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(θ in (−π, π], θ̇) of ``[sin θ, cos θ, θ̇]``."""
    theta = torch.remainder(angle(obs) + math.pi, 2 * math.pi) - math.pi
    return theta, obs[..., 2]


OPTIONS = {"none": NoContinuity(), "sampling": SamplingPenalty(lipschitz=2.0, weight=1e-2, num_samples=5)}


def fit(demos, continuity: str) -> ResidualDynamics:
    model = ResidualDynamics(3, 1, hidden=(256, 256)).fit_normalization(demos)
    loss = DynamicsLoss(make_dynamics_module(model), continuity=OPTIONS[continuity])
    make_offline_trainer(loss, make_buffer(demos, keys=DYNAMICS_KEYS), optim_steps=STEPS, batch_size=512,
                         progress_bar=False).train()
    return model


# %% [markdown]
# ## Labels from two models on two tasks
# BackTrack labels by batched Newton, rejected farther than 0.05 from their expert state. Colour: the oracle
# label error `‖F(s^G, a^G) − s*‖` (log scale); grey crosses: rejected labels.

# %%
fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True, sharey=True)
for row, name in enumerate(("pendulum_cont", "pendulum_disc")):
    task = TASKS[name]
    demos = collect_demonstrations(task.make_env(DEMOS, seed=0), task.make_expert(), DEMOS, task.horizon)
    for col, continuity in enumerate(("none", "sampling")):
        model = fit(demos, continuity)
        labels = CorrectiveLabeler(model, mode="backtrack", solver="newton", max_distance=0.05)(demos)
        ok = labels[labels["accepted"]]
        rejected = labels[~labels["accepted"]]
        error = oracle_label_error(ok, task.true_dynamics).clamp_min(1e-8)
        ax = axes[row, col]
        ax.scatter(*phase(demos["observation"]), s=1, color="k", alpha=0.3, label="expert states")
        points = ax.scatter(*phase(ok["observation"]), s=2, c=error.log10(), cmap="viridis", label="accepted labels")
        ax.scatter(*phase(rejected["observation"]), s=6, marker="x", color="grey", label="rejected")
        if name == "pendulum_disc":
            ax.axvline(DEFAULT_WALL_ANGLE, color="r", linewidth=1, label="wall")
        ax.set_title(f"{name}, dynamics={continuity}: {ok.shape[0]}/{labels.shape[0]} accepted, "
                     f"oracle error {error.mean():.1e}")
        fig.colorbar(points, ax=ax, label="log10 oracle error")
    axes[row, 0].set_ylabel("θ̇ (rad/s)")
for ax in axes[1]:
    ax.set_xlabel("θ (rad, 0 = hanging)")
axes[0, 0].legend(markerscale=4, fontsize=7, loc="lower left")
fig.tight_layout()
plt.show()

# %% [markdown]
# Two things to notice. The labels hug the expert trajectories: a BackTrack label is one step "behind" its
# expert state, so it only covers what one step of dynamics can reach. And near the wall the true dynamics
# are discontinuous: there the oracle errors are largest — exactly where the paper's continuity assumption
# fails and where the slack option lets the model skip transitions.
