"""Gymnasium envs the package has no module for, simple controllers that solve them, and their demonstrations
written as a trajectory npz or a local Minari dataset (for the ``task=gym`` tests and bad inputs)."""
from __future__ import annotations

import warnings
from pathlib import Path
from typing import Callable

import gymnasium as gym
import numpy as np
import torch

Controller = Callable[[np.ndarray], np.ndarray]


class PointReach(gym.Env):
    """A unit mass on a line pushed towards 0 by a force in [−1, 1]; ``info["at_goal"]`` within 0.05 of it."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, dt: float = 0.1) -> None:
        self.dt = dt
        self.state = np.zeros(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = np.array([self.np_random.uniform(-1, 1), 0.0])
        return self.state.astype(np.float32), {}

    def step(self, action):
        x, v = self.state
        v = v + self.dt * float(np.clip(action, -1, 1)[0])
        self.state = np.array([x + self.dt * v, v])
        at_goal = abs(self.state[0]) < 0.05
        return self.state.astype(np.float32), -abs(self.state[0]), False, False, {"at_goal": at_goal}


def make_point_reach(dt: float = 0.1) -> gym.Env:
    """The entry point ``gym_envs:make_point_reach`` (no time limit of its own: give task.max_episode_steps)."""
    return PointReach(dt)


def point_reach_expert() -> Callable:
    """The entry point ``gym_envs:point_reach_expert``: the controller below on torch observations."""
    return lambda observation: torch.from_numpy(point_reach_controller(observation.numpy()))


def point_reach_dynamics(observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """The entry point ``gym_envs:point_reach_dynamics``: ``PointReach``'s step on torch tensors (dt = 0.1)."""
    speed = observation[..., 1:] + 0.1 * action.clamp(-1, 1)
    return torch.cat((observation[..., :1] + 0.1 * speed, speed), -1)


def not_an_env() -> dict:
    return {"observation": 0}


def point_reach_controller(obs: np.ndarray) -> np.ndarray:
    return np.clip(-2.0 * obs[..., :1] - 2.0 * obs[..., 1:], -1, 1).astype(np.float32)


def pendulum_controller(obs: np.ndarray) -> np.ndarray:
    """``Pendulum-v1`` (θ̈ = 15 sin θ + 3u): pump energy to the upright value, then hold with PD."""
    cos, sin, speed = obs[..., 0], obs[..., 1], obs[..., 2]
    energy = 0.5 * speed ** 2 + 15.0 * cos  # 15 at rest upright
    swing = np.clip(0.5 * (15.0 - energy) * np.sign(speed + 1e-6), -2, 2)
    hold = np.clip(-(10.0 * np.arctan2(sin, cos) + 2.0 * speed), -2, 2)
    return np.where(cos > 0.85, hold, swing)[..., None].astype(np.float32)


# discrete-time LQR gain of InvertedPendulum-v5 linearised upright (Q = I, R = 1), observation = (qpos, qvel)
INVERTED_PENDULUM_GAIN = np.array([-0.5952, -7.2136, -1.0323, -1.3402])


def inverted_pendulum_controller(obs: np.ndarray) -> np.ndarray:
    return np.clip(-obs @ INVERTED_PENDULUM_GAIN, -3, 3)[..., None].astype(np.float32)


def rollouts(make: Callable[[], gym.Env], controller: Controller, episodes: int, steps: int, seed: int = 0) -> list[dict]:
    """``episodes`` episodes of ``controller`` (at most ``steps`` steps each): observations including the last."""
    env, out = make(), []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        observations, actions, rewards, terminated, truncated = [obs], [], [], [], []
        for t in range(steps):
            action = controller(obs)
            obs, reward, term, trunc, _ = env.step(action)
            observations.append(obs)
            actions.append(action)
            rewards.append(reward)
            terminated.append(term)
            truncated.append(trunc or (t == steps - 1 and not term))
            if term or trunc:
                break
        out.append({"observations": np.asarray(observations, np.float32), "actions": np.asarray(actions, np.float32),
                    "rewards": np.asarray(rewards, np.float64), "terminations": np.asarray(terminated),
                    "truncations": np.asarray(truncated)})
    env.close()
    return out


def write_npz(episodes: list[dict], path: Path) -> Path:
    """The trajectory npz of ``data=npz``: observations, actions and rewards by the state they leave (zero after
    each last state), ``terminals`` by the state reached, and ``episode_lengths``."""
    observations = np.concatenate([e["observations"] for e in episodes])
    actions = np.concatenate([np.concatenate([e["actions"], np.zeros_like(e["actions"][:1])]) for e in episodes])
    rewards = np.concatenate([np.r_[e["rewards"], 0.0] for e in episodes])
    terminals = np.concatenate([np.r_[False, e["terminations"]] for e in episodes])
    np.savez(path, observations=observations, actions=actions, rewards=rewards, terminals=terminals,
             episode_lengths=np.array([len(e["observations"]) for e in episodes]))
    return path


def write_minari(episodes: list[dict], dataset_id: str, root: Path, *, env_id: str | None = None,
                 observation_space: gym.Space | None = None, action_space: gym.Space | None = None) -> str:
    """A Minari dataset in the datasets folder ``root``, recording the env ``env_id`` (its spec and spaces) or,
    without one, only ``observation_space`` and ``action_space``."""
    import os

    import minari
    from minari.data_collector import EpisodeBuffer

    buffers = [EpisodeBuffer(id=i, observations=e["observations"], actions=e["actions"], rewards=e["rewards"],
                             terminations=e["terminations"], truncations=e["truncations"], infos={})
               for i, e in enumerate(episodes)]
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Minari asks for an author, a code link...
            minari.create_dataset_from_buffers(dataset_id=dataset_id, buffer=buffers, env=env_id,
                                               observation_space=observation_space, action_space=action_space,
                                               algorithm_name="controller", data_format="hdf5")
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH")
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous
    return dataset_id
