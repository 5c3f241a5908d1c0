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
# # CCIL on your own environment
#
# The 18 benchmark tasks each have an env wrapper, an expert and a config written for them. For any other
# gymnasium env with continuous actions there is one generic task, `task=gym`: it reads the observation and action
# spaces, their bounds and the episode length off the env itself, batches the env through gymnasium's vector env
# (seeded resets, one policy call for all episodes) and uses defaults documented in `conf/task/gym.yaml`. There is
# no expert: the demonstrations are yours, and the results' expert row holds their own returns.
#
# This notebook takes gymnasium's `Pendulum-v1`, which the package has no module for:
#
# 1. demonstrations from a simple controller, written as a local Minari dataset (nothing is downloaded),
# 2. the task recovered from the dataset's own metadata,
# 3. CCIL against BC on it, and the report's row,
# 4. an env that is not registered at all (an entry point), and what a wrong input gets.
#
# Set `CCIL_TUTORIALS_FAST=1` to run it in well under a minute (the numbers then mean nothing).

# %%
import logging
import os
import sys
import tempfile
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from hydra import compose, initialize_config_dir
from IPython.display import Markdown, display

from ccil_rl import report
from ccil_rl.config import register_configs
from ccil_rl.errors import CCILError
from ccil_rl.run import run
from ccil_rl.run.aggregate import format_table
from ccil_rl.run.task import make_task

torch.set_num_threads(1)
logging.getLogger("torchrl").setLevel(logging.WARNING)
warnings.filterwarnings("ignore", category=UserWarning)
FAST = os.environ.get("CCIL_TUTORIALS_FAST", "0") == "1"
EPISODES = 4 if FAST else 20
REPO = Path.cwd().parent
workdir = Path(tempfile.mkdtemp(prefix="ccil_env_"))
register_configs()


def config(*overrides: str):
    """The command line's config for ``overrides`` (``python -m ccil_rl <overrides>``)."""
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


# %% [markdown]
# ## 1. Demonstrations from a controller
# `Pendulum-v1` observes `(cos θ, sin θ, θ̇)` (θ = 0 upright) and takes a torque in [−2, 2]; its dynamics are
# θ̈ = 15 sin θ + 3u. A two-line controller swings it up: pump energy towards the upright value ½θ̇² + 15 cos θ = 15,
# then hold it there with a PD law. Any demonstrator works the same way — a trained policy, a planner, a person
# with a joystick: only the recorded observations, actions and rewards are used.

# %%
def controller(obs: np.ndarray) -> np.ndarray:
    cos, sin, speed = obs
    energy = 0.5 * speed ** 2 + 15.0 * cos
    swing = np.clip(0.5 * (15.0 - energy) * np.sign(speed + 1e-6), -2, 2)
    hold = np.clip(-(10.0 * np.arctan2(sin, cos) + 2.0 * speed), -2, 2)
    return np.array([hold if cos > 0.85 else swing], np.float32)


env = gym.make("Pendulum-v1")
episodes = []
for seed in range(EPISODES):
    obs, _ = env.reset(seed=seed)
    observations, actions, rewards = [obs], [], []
    for t in range(env.spec.max_episode_steps):
        actions.append(controller(obs))
        obs, reward, terminated, truncated, _ = env.step(actions[-1])
        observations.append(obs)
        rewards.append(reward)
    episodes.append((np.array(observations), np.array(actions), np.array(rewards), terminated, truncated))
print(f"{len(episodes)} episodes, return {np.mean([e[2].sum() for e in episodes]):.1f} on average")

# %% [markdown]
# [Minari](https://minari.farama.org) stores such episodes with the env they came from. `create_dataset_from_buffers`
# writes them under `$MINARI_DATASETS_PATH`; `env="Pendulum-v1"` records the env's spec (id, arguments, time limit)
# and spaces in the dataset's metadata. (A dataset from `minari download`, e.g. `mujoco/pusher/expert-v0`, carries the
# same metadata.) The same arrays could instead go to an `.npz` file for `data=npz`, as in `04_your_own_data`.

# %%
os.environ["MINARI_DATASETS_PATH"] = str(workdir / "minari")
import minari  # noqa: E402
from minari.data_collector import EpisodeBuffer  # noqa: E402

buffers = [EpisodeBuffer(id=i, observations=obs, actions=act, rewards=rew,
                         terminations=np.r_[np.zeros(len(rew) - 1, bool), term],
                         truncations=np.r_[np.zeros(len(rew) - 1, bool), trunc], infos={})
           for i, (obs, act, rew, term, trunc) in enumerate(episodes)]
dataset = minari.create_dataset_from_buffers(dataset_id="tutorial/pendulum/controller-v0", buffer=buffers,
                                             env="Pendulum-v1", algorithm_name="energy shaping + PD")
print(dataset.env_spec.id, dataset.env_spec.max_episode_steps, dataset.observation_space, dataset.action_space)

# %% [markdown]
# ## 2. The task, from the dataset alone
# `data=minari` without a task picks `task=gym`, and with no `task.env_id` the env is the one the dataset
# recorded (Minari's `recover_environment`). `make_task` builds what the pipeline needs from the env: dimensions,
# the action box (the policy's output range and the labels' clipping), the observation box (the demonstrations are
# checked against both), the episode length and a batched, seeded env factory. `task.env_id=...` names any
# registered env instead, `task.max_episode_steps` and `+task.env_kwargs.<name>=...` adjust it.

# %%
overrides = ["data=minari", "data.dataset_id=tutorial/pendulum/controller-v0", f"data.root={workdir / 'minari'}"]
task = make_task(config(*overrides))
print(task.name, "·", task.description)
print(f"observation {task.obs_dim} in [{task.observation_low.tolist()}, {task.observation_high.tolist()}], "
      f"action {task.action_dim} in [{task.action_low.tolist()}, {task.action_high.tolist()}], "
      f"{task.horizon} steps, expert: {task.make_expert}")
first = task.make_env(3, seed=0).reset()["observation"]
print("seeded resets:", torch.equal(first, task.make_env(3, seed=0).reset()["observation"]))

# %% [markdown]
# ## 3. CCIL against BC
# The run is the command line's: `python -m ccil_rl data=minari data.dataset_id=tutorial/pendulum/controller-v0
# data.root=... methods=[bc,ccil]`. `conf/task/gym.yaml` sets every stage: the sampling-penalty dynamics model,
# BackTrack labels without a distance filter (ε is in observation units, unknown for a new env), the release's
# BC policy. Here the `smoke` budget in fast mode, else `default` (three development seeds, 50 evaluation episodes,
# capped training); `budget=paper` is the published protocol.

# %%
budget = (["budget=smoke", "seeds=[0]", "budget.eval_episodes=2", "budget.max_policy_steps=50", "dynamics.hidden=[64,64]"]
          if FAST else ["budget=default"])
cfg = config(*overrides, "methods=[bc,ccil]", "progress=false", "logger.backend=none", *budget)
results = run(cfg, workdir / "run")
print(format_table(results))

# %% [markdown]
# The expert row is marked as the demonstrations' own returns (`results["expert"]["source"]`): there is no expert
# to evaluate, and the demonstrations are what the policies imitate. The results file has the benchmark's schema,
# so the report reads it like the committed ones: here its row of the main table.

# %%
print(results["expert"])
display(Markdown(report.main_table({"Pendulum-v1": results}, workdir)))

# %% [markdown]
# ## 4. An env that is not registered, and wrong inputs
# `task.entry_point=package.module:function` names a function returning a `gymnasium.Env` (called with
# `task.env_kwargs`); its module must be importable, e.g. from the directory `python -m ccil_rl` runs in.
# `task.success_key` names the `info` flag of success, scored as MetaWorld's (set at some step; at the last step
# beside it). Here a point mass pushed to the origin, written to a module in the work folder.

# %%
(workdir / "my_envs.py").write_text('''
import gymnasium as gym
import numpy as np


class PointReach(gym.Env):
    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = np.array([self.np_random.uniform(-1, 1), 0.0])
        return self.state.astype(np.float32), {}

    def step(self, action):
        x, v = self.state
        v = v + 0.1 * float(np.clip(action, -1, 1)[0])
        self.state = np.array([x + 0.1 * v, v])
        return self.state.astype(np.float32), -abs(self.state[0]), False, False, {"at_goal": abs(self.state[0]) < 0.05}


def make_env():
    return PointReach()
''')
sys.path.insert(0, str(workdir))
reach = make_task(config("task=gym", "task.entry_point=my_envs:make_env", "task.max_episode_steps=100",
                         "task.success_key=at_goal"))
print(reach.name, reach.obs_dim, reach.action_dim, reach.horizon, reach.success_fn.__name__)

# %% [markdown]
# A mistake stops the run before anything is trained or written, with one line naming the field
# (`docs/errors.md` lists every case): a discrete action space, an env id gymnasium does not know, an entry point
# that does not import, demonstrations that do not fit the env's spaces.

# %%
def error_of(*overrides: str) -> str:
    try:
        run(config(*overrides, *budget, "progress=false", "logger.backend=none"), workdir / "wrong")
    except CCILError as err:
        return str(err)
    return "no error"


for wrong in (["task=gym", "task.env_id=CartPole-v1"], ["task=gym", "task.env_id=Pendulum-v9"],
              ["task=gym", "task.entry_point=no_such_module:make_env"],
              ["task.env_id=Pendulum-v1"],  # the env fields belong to task=gym, not to a registered task
              [*overrides, "task.env_id=MountainCarContinuous-v0"]):  # the pendulum's data for another env
    print(f"{wrong[-1]}\n    {error_of(*wrong)}")
