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
# # Quickstart: CCIL on the pendulum in a plain TorchRL script
#
# This notebook builds the whole CCIL pipeline from its pieces — no Hydra, no `ccil_rl.run` — so you can
# see what each component consumes and produces:
#
# 1. expert demonstrations in TorchRL's TED layout,
# 2. a locally Lipschitz dynamics model trained by a `torchrl.trainers.Trainer`,
# 3. corrective labels from the `CorrectiveLabeler`,
# 4. BC, NoiseBC (a `StateNoise` transform on the expert buffer) and CCIL (expert + labels, mixed 1:1),
# 5. a batched, seeded evaluation.
#
# Set `CCIL_TUTORIALS_FAST=1` to run it in a few seconds (the numbers then mean nothing).

# %%
import os

import matplotlib.pyplot as plt
import torch
from torchrl.objectives import BCLoss

from ccil_rl import (DYNAMICS_KEYS, TASKS, CorrectiveLabeler, DynamicsLoss, ResidualDynamics, StateNoise,
                     collect_demonstrations, make_bc_policy, make_buffer, make_dynamics_module,
                     make_mixed_buffer, make_offline_trainer, oracle_label_error)
from ccil_rl.evaluation import evaluate_policy
from ccil_rl.objectives.continuity import SamplingPenalty

FAST = os.environ.get("CCIL_TUTORIALS_FAST", "0") == "1"
DEMOS, DYN_STEPS, BC_STEPS, EPISODES = (4, 100, 200, 10) if FAST else (50, 2000, 5000, 100)
torch.manual_seed(0)

# %% [markdown]
# ## 1. Demonstrations
# `task.make_env(num_envs, seed)` is a batched pure-torch pendulum: every episode of the batch runs in one
# tensor op. The expert is the appendix's LQR + energy-shaping controller, as a `TensorDictModule`.

# %%
task = TASKS["pendulum_cont"]
demos = collect_demonstrations(task.make_env(DEMOS, seed=0), task.make_expert(), DEMOS, task.horizon)
demos

# %% [markdown]
# ## 2. A locally Lipschitz dynamics model
# `ResidualDynamics` predicts `s' − s` and keeps its normalisation inside; `DynamicsLoss` adds the sampling
# penalty `λ·E max(‖ĝ(x+Δ) − ĝ(x)‖/‖Δ‖ − L, 0)`. `make_offline_trainer` wraps a TorchRL `Trainer` whose
# `process_optim_batch` hook samples the replay buffer.

# %%
model = ResidualDynamics(task.obs_dim, task.action_dim, hidden=(256, 256)).fit_normalization(demos)
dynamics_loss = DynamicsLoss(make_dynamics_module(model),
                             continuity=SamplingPenalty(lipschitz=2.0, weight=1e-3, num_samples=5))
make_offline_trainer(dynamics_loss, make_buffer(demos, keys=DYNAMICS_KEYS), optim_steps=DYN_STEPS,
                     batch_size=512, progress_bar=False).train()
with torch.no_grad():
    error = (model(demos["observation"], demos["action"]) - demos["next", "observation"]).norm(dim=-1)
print(f"one-step prediction error: mean {error.mean():.2e}, max {error.max():.2e}")

# %% [markdown]
# ## 3. Corrective labels
# BackTrack: find `s^G` with `s^G + f̂(s^G, a*_t) = s*_t` by batched Newton. Labels farther than
# `max_distance` from the expert state are rejected. The pendulum's true one-step map tells us how good the
# accepted labels really are (the *oracle label error*).

# %%
labeler = CorrectiveLabeler(model, mode="backtrack", solver="newton", max_distance=0.2)
labels = labeler(demos)
accepted = labels[labels["accepted"]]
oracle = oracle_label_error(accepted, task.true_dynamics)
print(f"{accepted.shape[0]} of {labels.shape[0]} labels accepted; oracle error mean {oracle.mean():.2e}")

# %% [markdown]
# ## 4. Three policies that differ only in their data
# The same BC policy and `BCLoss`; NoiseBC perturbs the expert buffer's observations on every sample, CCIL
# samples expert data and accepted labels 1:1 through TorchRL's `OfflineToOnlineReplayBuffer`.

# %%
buffers = {
    "bc": make_buffer(demos),
    "noisebc": make_buffer(demos, transform=StateNoise(0.01, scale=demos["observation"].std(0))),
    "ccil": make_mixed_buffer(make_buffer(demos), accepted, expert_fraction=0.5),
}
scores = {}
for name, buffer in buffers.items():
    torch.manual_seed(0)
    policy = make_bc_policy(task.obs_dim, task.action_dim, task.action_low, task.action_high,
                            observations=demos["observation"], actions=demos["action"])
    make_offline_trainer(BCLoss(policy, loss_function="mse"), buffer, optim_steps=BC_STEPS, batch_size=512,
                         progress_bar=False).train()
    scores[name] = evaluate_policy(task.make_env, policy, episodes=EPISODES, max_steps=task.horizon, seed=1234,
                                   success_fn=task.success_fn)
    print(f"{name:8s} return {scores[name]['return_mean']:9.1f}  success {scores[name]['success_rate']:.0%}")

# %% [markdown]
# ## 5. Look at the result
# One seed is an anecdote: for claims, choose the settings on development seeds
# (`python -m ccil_rl.protocol.select budget=paper`), then run `python -m ccil_rl budget=paper` (10 held-out
# seeds) and read `results.json`'s `comparisons` (docs/protocol.md).

# %%
expert = evaluate_policy(task.make_env, task.make_expert(), episodes=EPISODES, max_steps=task.horizon, seed=1234)
fig, ax = plt.subplots(figsize=(5, 3))
ax.bar(list(scores), [s["return_mean"] for s in scores.values()], color=["#888", "#58a", "#d62"])
ax.axhline(expert["return_mean"], color="k", linestyle="--", label="expert")
ax.set_ylabel("mean return")
ax.legend()
plt.show()
