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
# # Dynamics models and their continuity
#
# CCIL's labels are only as good as the learned dynamics `s' = s + f̂(s, a)` *near* the data: the theorems bound
# a label's error by the model's error ε plus a local Lipschitz constant `K` of `f̂` times the distance to the
# expert state. So a dynamics model is judged by two numbers, not one:
#
# - **ε**, its one-step prediction error on held-out episodes, and
# - **K = ‖∂f̂/∂s‖₂**, its local Lipschitz constant at the data (what the label solvers actually see).
#
# `DynamicsLoss` offers five continuity options to train it with (`ccil_rl.objectives.continuity`) — `NoContinuity`,
# `SpectralCap`, `SamplingPenalty`, `JacobianPenalty` and `Slack`. This
# notebook trains each on the same demonstrations of two pendulums, the smooth swing-up (`pendulum_cont`) and the
# one with a wall that reverses the velocity (`pendulum_disc`, a discontinuous map), and plots both numbers. At
# the end, the appendix's bound-based model selection picks a model from a small grid without looking at any
# return.
#
# Set `CCIL_TUTORIALS_FAST=1` to run it in seconds (the numbers then mean little).

# %%
import logging
import os
import time

import matplotlib.pyplot as plt
import torch
from omegaconf import OmegaConf

from ccil_rl import (DYNAMICS_KEYS, TASKS, DynamicsLoss, ResidualDynamics, collect_demonstrations, make_buffer,
                     make_dynamics_module, make_offline_trainer)
from ccil_rl.config import DynamicsConfig, DynamicsSelectionConfig
from ccil_rl.data.demos import split_episodes
from ccil_rl.modules.lipschitz import jacobian_spectral_norm
from ccil_rl.objectives.continuity import (Continuity, JacobianPenalty, NoContinuity, SamplingPenalty, Slack, SpectralCap,
                                           continuity_node)
from ccil_rl.run.stages import train_dynamics
from ccil_rl.selection import select_dynamics

torch.set_num_threads(1)
logging.getLogger("torchrl").setLevel(logging.WARNING)
FAST = os.environ.get("CCIL_TUTORIALS_FAST", "0") == "1"
DEMOS, STEPS, PROBES = (4, 150, 500) if FAST else (30, 1500, 2000)
torch.manual_seed(0)

# %% [markdown]
# ## Demonstrations, split by episode
# Validation episodes are whole trajectories the model never trains on, so ε measures generalisation along new
# swing-ups rather than memorised transitions.

# %%
data = {}
for name in ("pendulum_cont", "pendulum_disc"):
    task = TASKS[name]
    demos = collect_demonstrations(task.make_env(DEMOS, seed=0), task.make_expert(), DEMOS, task.horizon)
    data[name] = split_episodes(demos, validation_fraction=0.25, seed=0)
    print(f"{name}: {data[name][0].shape[0]} training and {data[name][1].shape[0]} validation transitions")

# %% [markdown]
# ## One model per continuity option
# All penalties act on the network between *normalised* inputs and *normalised* residuals, so one `L = 2` and
# one `λ` mean the same thing for every option. Each option is one dataclass holding its own settings; on the
# command line `dynamics=<name>` (or `dynamics/continuity=<name>`) picks it and `dynamics.continuity.<field>=...`
# sets a field:
#
# | option (config name) | what it does |
# |---|---|
# | `NoContinuity()` (`none`) | plain MSE |
# | `SpectralCap(cap)` (`spectral`) | after every step, each layer is rescaled to `‖W‖₂ ≤ cap` (its `projection`, a `post_optim` hook), so the network is globally `cap³`-Lipschitz |
# | `SamplingPenalty(lipschitz, weight, sigma, num_samples, fraction)` (`sampling`) | `λ·E max(‖ĝ(x+Δ) − ĝ(x)‖/‖Δ‖ − L, 0)` with small random `Δ` |
# | `JacobianPenalty(lipschitz, weight, power_iterations, fraction)` (`jacobian`) | `λ·max(‖J_ĝ(x)‖₂ − L, 0)` at the data points, by power iteration |
# | `Slack(cost, penalty)` (`slack`) | a slack network may down-weight transitions it cannot fit smoothly, paying `β = cost` per skipped sample; `penalty` applies to the kept ones |
#
# K is measured with `ResidualDynamics.state_jacobian_norm` (power iteration on Jacobian-vector products) at
# training states. The pendulum is ours, so we also know the *true* local constant: the same norm of the real
# one-step map's residual `F(s, a) − s` at the same states.

# %%
OPTIONS = {
    "none": NoContinuity(),
    "spectral": SpectralCap(cap=2.0),
    "sampling": SamplingPenalty(lipschitz=2.0, weight=1e-2),
    "jacobian": JacobianPenalty(lipschitz=2.0, weight=1e-2, power_iterations=1),
    "slack": Slack(penalty=SamplingPenalty(lipschitz=2.0, weight=1e-2)),
}


def fit(train, continuity: Continuity) -> ResidualDynamics:
    torch.manual_seed(0)
    model = ResidualDynamics(3, 1, hidden=(256, 256)).fit_normalization(train)
    loss = DynamicsLoss(make_dynamics_module(model), continuity=continuity)  # Slack makes its slack network here
    projection = continuity.projection(model)  # SpectralCap's, None for the others
    make_offline_trainer(loss, make_buffer(train, keys=DYNAMICS_KEYS), optim_steps=STEPS, batch_size=512,
                         post_optim=projection, progress_bar=False).train()
    if projection is not None:
        projection.exact()
    return model


figures, true_local = {}, {}
for name, (train, validation) in data.items():
    probe = train[torch.randperm(train.shape[0], generator=torch.Generator().manual_seed(0))[:PROBES]]
    true_local[name] = jacobian_spectral_norm(lambda s: TASKS[name].true_dynamics(s, probe["action"]) - s,
                                              probe["observation"], iterations=20)
    print(f"{name}  (true map: K mean {true_local[name].mean():.3f}, max {true_local[name].max():.3f})")
    figures[name] = {}
    for continuity, option in OPTIONS.items():
        start = time.perf_counter()
        model = fit(train, option)
        with torch.no_grad():
            pred = model(validation["observation"], validation["action"])
        error = (pred - validation["next", "observation"]).norm(dim=-1)
        local = model.state_jacobian_norm(probe["observation"], probe["action"], iterations=20)
        figures[name][continuity] = {"error": error, "local": local}
        print(f"  {continuity:9s} ε {error.mean():.2e}   K mean {local.mean():.3f}  max {local.max():7.3f}   "
              f"network bound {model.network_lipschitz_bound():7.1f}   ({time.perf_counter() - start:.1f} s)")

# %% [markdown]
# ## Error and smoothness side by side
# Left: the mean validation error ε (bars) and its 95th percentile (dots). Middle: the mean and largest local
# constant K, with the true map's mean as a dashed line. Right: the distribution of K over the training states
# (log scale), the true map's in grey.

# %%
names = list(OPTIONS)
colors = [f"C{i}" for i in range(len(names))]
fig, axes = plt.subplots(2, 3, figsize=(15, 7.5))
for row, (task_name, per_option) in enumerate(figures.items()):
    ax = axes[row, 0]
    ax.bar(names, [f["error"].mean() for f in per_option.values()], color=colors)
    ax.scatter(names, [f["error"].quantile(0.95) for f in per_option.values()], color="k", zorder=3,
               label="95th percentile")
    ax.set_yscale("log")
    ax.set_ylabel(f"{task_name}\nvalidation error ‖ŝ' − s'‖")
    ax.legend(fontsize=8)
    ax = axes[row, 1]
    ax.bar(names, [f["local"].mean() for f in per_option.values()], color=colors, label="mean")
    ax.scatter(names, [f["local"].max() for f in per_option.values()], color="k", marker="^", zorder=3, label="max")
    ax.axhline(true_local[task_name].mean(), color="k", linestyle="--", linewidth=1, label="true map, mean")
    ax.set_yscale("log")
    ax.set_ylabel("local Lipschitz K = ‖∂f̂/∂s‖₂")
    ax.legend(fontsize=8)
    ax = axes[row, 2]
    values = torch.cat([f["local"] for f in per_option.values()] + [true_local[task_name]]).clamp_min(1e-4)
    bins = torch.logspace(values.min().log10().item(), values.max().log10().item(), 40).numpy()
    ax.hist(true_local[task_name].numpy(), bins=bins, histtype="stepfilled", color="grey", alpha=0.3,
            label="true map")
    for name, color in zip(names, colors):
        ax.hist(per_option[name]["local"].numpy(), bins=bins, histtype="step", color=color, linewidth=1.5, label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylabel("training states")
    ax.legend(fontsize=7)
axes[1, 2].set_xlabel("local Lipschitz K")
fig.tight_layout()
plt.show()

# %% [markdown]
# How to read it. On the smooth pendulum every option fits well and every model's K sits on the true map's: the
# data pin the model down and the constraints cost little. The wall changes that. The true map jumps there (its
# derivative stays moderate on either side, but the map itself is discontinuous), and a network that fits the
# jump becomes steep: the unconstrained model's largest K is many times the true map's largest, and its global
# bound (the product of its layers' norms) is in the hundreds. With this small `λ` the `sampling` and `jacobian`
# penalties barely change that. `spectral` caps the global bound at `cap³ = 8`, and `slack` lets the model skip
# the impact transitions instead of fitting them; both bring the tail of K back to the true map's scale, and in a
# full run neither pays for it in mean validation error. In fast mode the models are undertrained and the
# differences are smaller.

# %% [markdown]
# ## Choosing a model by the bound (appendix D.3)
# `select_dynamics` trains a grid of sampling-penalty models plus an unconstrained one and keeps the one with the
# smallest label-error bound — here BackTrack's `ε + 2·K·‖C‖` (Theorem 4.2), with `C` the mean expert step and K
# the largest measured local constant. It uses the training and validation episodes only, never a return.
# `ccil_rl.run.stages.train_dynamics` is the pipeline's fitting function, which takes a `DynamicsConfig`; on the command
# line the same selection is `dynamics=bound_selection`.

# %%
train, validation = data["pendulum_disc"]
dcfg = OmegaConf.structured(DynamicsConfig(
    continuity=continuity_node(SamplingPenalty()), hidden=[256, 256],
    selection=DynamicsSelectionConfig(mode="bound", lipschitz=[2.0, 10.0], penalty_weight=[0.5], sampling_sigma=[3e-4]),
))
model, chosen, record = select_dynamics(
    train, validation, dcfg, "backtrack",
    fit=lambda cfg, index: train_dynamics(train, validation, cfg, seed=index, max_steps=STEPS, progress=False),
)
print(f"pendulum_disc, criterion {record['criterion']}, ‖C‖ = {record['c_norm']:.4f}")
for cand in record["candidates"]:
    params = ", ".join(f"{k}={cand[k]}" for k in ("continuity", "lipschitz", "penalty_weight") if k in cand)
    print(f"{'→' if cand['chosen'] else ' '} {params:52s} ε {cand['validation_error']:.2e}  "
          f"K {cand['lipschitz_measured']:7.3f}  bound {cand['bound']:.3e}")

# %% [markdown]
# Unlike the small `λ` above, `λ = 0.5` makes the sampling penalty bind: in a full run the `L = 2` model's K is
# well below the unconstrained model's at a similar ε, and the bound prefers it. The full appendix grid
# (`L̄ ∈ {2, 3, 5, 10} × λ ∈ {0.3, 0.5} × σ ∈ {1e-4, 3e-4, 5e-4}`, 24 models) is the default of
# `DynamicsSelectionConfig`; every candidate's figures end up in `results.json` under `dynamics_selection`.
