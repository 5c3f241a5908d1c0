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
# # Your own data and your own tasks
#
# Everything downstream of the demonstrations — dynamics, labels, policies — reads one layout: a flat TensorDict
# of transitions in TorchRL's TED format (`observation`, `action`, `episode`, `("next", ...)`). This notebook
# brings data into that layout from the places it usually lives:
#
# 1. an `.npz` file of trajectories, and what happens when the file is wrong,
# 2. a Minari dataset (created here in a temporary folder: nothing is downloaded),
# 3. the paper's own D4RL demonstrations, which ship with the package,
# 4. a MetaWorld task, whose scripted expert we roll out, then train BC and CCIL on its demonstrations.
#
# Set `CCIL_TUTORIALS_FAST=1` to run it in well under a minute (the numbers then mean nothing).

# %%
import logging
import os
import tempfile
import warnings
from pathlib import Path

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np
import torch
from torchrl.objectives import BCLoss

from ccil_rl import (DYNAMICS_KEYS, CorrectiveLabeler, DynamicsLoss, ResidualDynamics, collect_demonstrations,
                     get_task, load_demonstrations, make_bc_policy, make_buffer, make_dynamics_module,
                     make_mixed_buffer, make_offline_trainer, save_demonstrations, validate_demonstrations)
from ccil_rl.data.loaders import load_minari
from ccil_rl.datasets import paper_data_path
from ccil_rl.errors import DataError
from ccil_rl.evaluation import evaluate_policy
from ccil_rl.objectives.continuity import SamplingPenalty

torch.set_num_threads(1)
logging.getLogger("torchrl").setLevel(logging.WARNING)
warnings.filterwarnings("ignore", message="The name target_actor_network_params")
FAST = os.environ.get("CCIL_TUTORIALS_FAST", "0") == "1"
MW_DEMOS, MW_HORIZON, DYN_STEPS, BC_STEPS, EPISODES = (2, 100, 100, 200, 2) if FAST else (10, 500, 2000, 3000, 10)
torch.manual_seed(0)
workdir = Path(tempfile.mkdtemp(prefix="ccil_data_"))

# %% [markdown]
# ## 1. An npz file of trajectories
# The simplest format to produce from any simulator or robot log is three arrays:
#
# - `observations` `[N, obs_dim]`: every trajectory's states, one after the other, *including* its last state;
# - `actions` `[N, action_dim]`: the action taken in each state (the value in a trajectory's last row is unused);
# - `episode_lengths` `[num_trajectories]`: how many rows each trajectory has.
#
# A trajectory of length T gives T − 1 transitions `(obs[t], act[t], obs[t+1])`; optional `rewards` and
# `terminals` arrays are read too. Here we make such a file from a few pendulum swing-ups.

# %%
pendulum = get_task("pendulum_cont")
demos = collect_demonstrations(pendulum.make_env(3, seed=0), pendulum.make_expert(), 3, pendulum.horizon)

observations, actions, lengths = [], [], []
for episode in demos["episode"].unique():
    ep = demos[demos["episode"] == episode]
    observations.append(torch.cat([ep["observation"], ep["next", "observation"][-1:]]))
    actions.append(torch.cat([ep["action"], torch.zeros(1, pendulum.action_dim)]))
    lengths.append(ep.shape[0] + 1)
np.savez(workdir / "my_demos.npz", observations=torch.cat(observations).numpy(),
         actions=torch.cat(actions).numpy(), episode_lengths=np.array(lengths))

loaded = load_demonstrations(workdir / "my_demos.npz")
validate_demonstrations(loaded, obs_dim=pendulum.obs_dim, action_dim=pendulum.action_dim,
                        action_low=pendulum.action_low, action_high=pendulum.action_high)
print(f"{loaded.shape[0]} transitions in {loaded['episode'].unique().numel()} episodes; "
      f"identical to the originals: {torch.equal(loaded['observation'], demos['observation'])}")
loaded

# %% [markdown]
# `save_demonstrations` writes the TED layout itself to one npz (atomically) and `load_demonstrations` reads
# either format back. On the command line the same file is `python -m ccil_rl data=npz data.path=my_demos.npz`.

# %%
save_demonstrations(demos, workdir / "ted_demos.npz")
print(torch.equal(load_demonstrations(workdir / "ted_demos.npz")["action"], demos["action"]))

# %% [markdown]
# ### When the file is wrong
# Loading and validation stop at the first problem with a `DataError` of one line that names the field and,
# where it helps, the row. (The command line prints the same line as `error: ...` and exits non-zero, without a
# traceback.) A few deliberately broken variants of the file above:

# %%
good = dict(np.load(workdir / "my_demos.npz"))
broken = {
    "lengths_do_not_add_up.npz": {**good, "episode_lengths": good["episode_lengths"] + 1},
    "torque_out_of_range.npz": {**good, "actions": good["actions"] * 10},
    "a_nan.npz": {**good, "observations": np.where(np.arange(len(good["observations"]))[:, None] == 42, np.nan,
                                                   good["observations"])},
    "no_actions.npz": {k: v for k, v in good.items() if k != "actions"},
}
for name, arrays in broken.items():
    np.savez(workdir / name, **arrays)
    try:
        validate_demonstrations(load_demonstrations(workdir / name), obs_dim=pendulum.obs_dim,
                                action_dim=pendulum.action_dim, action_low=pendulum.action_low,
                                action_high=pendulum.action_high, source=f"'{name}'")
    except DataError as err:
        print(f"DataError: {err}")

# %% [markdown]
# ## 2. A Minari dataset
# [Minari](https://minari.farama.org) stores offline datasets under `$MINARI_DATASETS_PATH`. Here we write the
# same pendulum episodes as a Minari dataset into a temporary folder with `minari.create_dataset_from_buffers`,
# then read it back with `load_minari`, which uses Minari's own episode iterator. Any dataset you downloaded with
# `minari download ...` loads the same way, and `python -m ccil_rl data=minari data.dataset_id=...` uses it.

# %%
os.environ["MINARI_DATASETS_PATH"] = str(workdir / "minari")
import minari  # noqa: E402
from minari.data_collector import EpisodeBuffer  # noqa: E402

buffers = []
for i, episode in enumerate(demos["episode"].unique()):
    ep = demos[demos["episode"] == episode]
    steps = ep.shape[0]
    buffers.append(EpisodeBuffer(
        id=i, observations=torch.cat([ep["observation"], ep["next", "observation"][-1:]]).numpy(),
        actions=ep["action"].numpy(), rewards=ep["next", "reward"].reshape(-1).numpy(),
        terminations=ep["next", "terminated"].reshape(-1).numpy(), truncations=ep["next", "truncated"].reshape(-1).numpy(),
        infos={},
    ))
with warnings.catch_warnings():
    warnings.simplefilter("ignore", UserWarning)  # Minari asks for an author, a code link, an env spec...
    minari.create_dataset_from_buffers(
        dataset_id="ccil/pendulum/expert-v0", buffer=buffers, algorithm_name="LQR + energy shaping",
        description="pendulum swing-up demonstrations of ccil_rl's expert",
        observation_space=gym.spaces.Box(-np.inf, np.inf, (pendulum.obs_dim,), np.float32),
        action_space=gym.spaces.Box(pendulum.action_low.numpy(), pendulum.action_high.numpy()),
    )
from_minari = load_minari("ccil/pendulum/expert-v0", num_episodes=2)
validate_demonstrations(from_minari, obs_dim=pendulum.obs_dim, action_dim=pendulum.action_dim)
print(f"{from_minari['episode'].unique().numel()} episodes, {from_minari.shape[0]} transitions; same states as "
      f"collected: {torch.equal(from_minari['observation'], demos['observation'][: from_minari.shape[0]])}")

# %% [markdown]
# ## 3. The paper's D4RL demonstrations
# The authors trained on prefixes of D4RL's `hopper-expert-v2` and `walker2d-expert-v2`; those exact files ship
# in `ccil_rl/datasets/d4rl/` (CC BY 4.0) in the trajectory npz format of section 1, and `data=d4rl_paper`
# selects them. (`data=d4rl data.dataset_id=hopper-expert-v2` reads a full D4RL dataset from TorchRL's cache.)

# %%
hopper = get_task("hopper")
d4rl = validate_demonstrations(load_demonstrations(paper_data_path("hopper")), obs_dim=hopper.obs_dim,
                               action_dim=hopper.action_dim, action_low=hopper.action_low,
                               action_high=hopper.action_high)
steps = torch.bincount(d4rl["episode"])
print(f"hopper: {steps.numel()} episodes, {d4rl.shape[0]} transitions, {steps.min()}–{steps.max()} steps each")

# %% [markdown]
# ## 4. A MetaWorld task: demonstrations, BC and CCIL
# A `TaskSpec` (from `get_task`) bundles what the pipeline needs: a batched, seeded env factory, an expert,
# dimensions, the action box and a success test. `metaworld_drawer_close` runs MetaWorld's MT1 drawer-close
# (each row of the batched env is its own seeded MuJoCo env) with MetaWorld's scripted policy as expert;
# only episodes that reach success are kept as demonstrations. Each MetaWorld env takes about a second to build,
# so we keep the numbers small.

# %%
task = get_task("metaworld_drawer_close")
print(task.description)
env = task.make_env(MW_DEMOS, seed=0)
mw_demos = collect_demonstrations(env, task.make_expert(), MW_DEMOS, MW_HORIZON, success_fn=task.success_fn,
                                  only_successful=True)
env.close()
validate_demonstrations(mw_demos, obs_dim=task.obs_dim, action_dim=task.action_dim, action_low=task.action_low,
                        action_high=task.action_high)
print(f"{mw_demos['episode'].unique().numel()} successful demonstrations, {mw_demos.shape[0]} transitions")

# %% [markdown]
# The same pieces as on the pendulum, with the release's settings for this task: a sampling-penalty dynamics
# model (`L = 3`, `λ = 5e-4`), BackTrack labels solved by Newton, labels rejected farther than 10 from their expert
# state. BC and CCIL get the same policy network and the same number of optimiser steps; CCIL's batches are
# half expert data, half accepted labels.

# %%
model = ResidualDynamics(task.obs_dim, task.action_dim, hidden=(256, 256)).fit_normalization(mw_demos)
loss = DynamicsLoss(make_dynamics_module(model), continuity=SamplingPenalty(lipschitz=3.0, weight=5e-4, num_samples=1))
make_offline_trainer(loss, make_buffer(mw_demos, keys=DYNAMICS_KEYS), optim_steps=DYN_STEPS, batch_size=512,
                     progress_bar=False).train()
labels = CorrectiveLabeler(model, mode="backtrack", solver="newton", max_distance=10.0)(mw_demos)
accepted = labels[labels["accepted"]]
print(f"{accepted.shape[0]} of {labels.shape[0]} labels accepted, mean distance to their expert state "
      f"{accepted['distance'].mean():.3f}")

scores = {}
for name, buffer in {"bc": make_buffer(mw_demos),
                     "ccil": make_mixed_buffer(make_buffer(mw_demos), accepted, expert_fraction=0.5)}.items():
    torch.manual_seed(0)
    policy = make_bc_policy(task.obs_dim, task.action_dim, task.action_low, task.action_high,
                            observations=mw_demos["observation"], actions=mw_demos["action"])
    make_offline_trainer(BCLoss(policy, loss_function="mse"), buffer, optim_steps=BC_STEPS, batch_size=512,
                         progress_bar=False).train()
    scores[name] = evaluate_policy(task.make_env, policy, episodes=EPISODES, max_steps=MW_HORIZON, seed=1234,
                                   success_fn=task.success_fn)
    print(f"{name:5s} return {scores[name]['return_mean']:8.1f}  success {scores[name]['success_rate']:.0%}")

# %%
fig, axes = plt.subplots(1, 2, figsize=(9, 3))
for ax, key, label in zip(axes, ("returns", "success"), ("return per episode", "success")):
    for i, (name, score) in enumerate(scores.items()):
        ax.bar(i, np.mean(score[key]), color=f"C{i}", alpha=0.7)
        ax.scatter([i] * len(score[key]), score[key], color="k", s=10)
    ax.set_xticks(range(len(scores)), [name.upper() for name in scores])
    ax.set_ylabel(label)
axes[0].set_title(f"drawer-close, {EPISODES} evaluation episodes of {MW_HORIZON} steps", fontsize=9)
fig.tight_layout()
plt.show()

# %% [markdown]
# Drawer-close is among the easier MetaWorld tasks, and one training seed with a handful of demonstrations is an
# anecdote; for a comparison, choose its settings on development seeds
# (`python -m ccil_rl.protocol.select task=metaworld_drawer_close budget=paper`), then run
# `python -m ccil_rl task=metaworld_drawer_close budget=paper` (the benchmark notebook shows how to sweep seeds). Your own task plugs in the same way: a `TaskSpec` with a
# `make_env(num_envs, seed)` returning a batched TorchRL env and an expert module is all the code above uses;
# for the command line, add it to the `TASKS` of a domain module listed in `ccil_rl/tasks.py` and give it a
# `conf/task/<name>.yaml`.
