"""Demonstrations of an LQR controller on gymnasium's MuJoCo cart-pole envs, as a trajectory npz for ``data=npz``.

``python scripts/inverted_pendulum_demos.py InvertedDoublePendulum-v5 --episodes 10 --out FILE.npz``

The gain is the discrete-time LQR (Q = I, R = 1) of the env's own step linearised upright by finite differences
(MuJoCo reset to each perturbed state), so no expert is trained. Observations map back to the state (qpos, qvel):
InvertedPendulum-v5 observes it directly; InvertedDoublePendulum-v5 observes the cart position, sin and cos of
both hinge angles, the (clipped) velocities and a constraint force. Needs scipy (the dev extra).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
from scipy.linalg import solve_discrete_are

ENVS = ("InvertedPendulum-v5", "InvertedDoublePendulum-v5")


def state_of(env_id: str, obs: np.ndarray) -> np.ndarray:
    """(qpos, qvel) from an observation of ``env_id``."""
    if env_id == "InvertedPendulum-v5":
        return obs
    angles = np.arctan2(obs[1:3], obs[3:5])
    return np.concatenate([obs[:1], angles, obs[5:8]])


def lqr_gain(env_id: str, eps: float = 1e-5) -> np.ndarray:
    """``K`` with ``action = −K · state``, from the env step linearised at the upright rest state."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    nq, nx, nu = env.model.nq, env.model.nq + env.model.nv, env.model.nu

    def step(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        env.set_state(x[:nq], x[nq:])
        env.do_simulation(u, env.frame_skip)
        return np.concatenate([env.data.qpos, env.data.qvel])

    x0, u0 = np.zeros(nx), np.zeros(nu)
    f0 = step(x0, u0)
    a = np.stack([(step(x0 + eps * e, u0) - f0) / eps for e in np.eye(nx)], 1)
    b = np.stack([(step(x0, u0 + eps * e) - f0) / eps for e in np.eye(nu)], 1)
    p = solve_discrete_are(a, b, np.eye(nx), np.eye(nu))
    return np.linalg.solve(np.eye(nu) + b.T @ p @ b, b.T @ p @ a)


def demonstrations(env_id: str, episodes: int, seed: int) -> dict[str, np.ndarray]:
    """The trajectory arrays of ``episodes`` LQR episodes from reset seeds ``seed, seed + 1, …``."""
    gain, env = lqr_gain(env_id), gym.make(env_id)
    low, high = env.action_space.low, env.action_space.high
    arrays: dict[str, list] = {"observations": [], "actions": [], "rewards": [], "terminals": [], "episode_lengths": []}
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        observations, actions, rewards, terminals = [obs], [], [], [False]
        done = False
        while not done:
            actions.append(np.clip(-gain @ state_of(env_id, obs), low, high).astype(np.float32))
            obs, reward, terminated, truncated, _ = env.step(actions[-1])
            observations.append(obs)
            rewards.append(reward)
            terminals.append(terminated)
            done = terminated or truncated
        # actions and rewards by the state they leave (none after the last), terminals by the state reached
        arrays["observations"] += observations
        arrays["actions"] += actions + [np.zeros_like(low)]
        arrays["rewards"] += rewards + [0.0]
        arrays["terminals"] += terminals
        arrays["episode_lengths"].append(len(observations))
    return {k: np.asarray(v, np.float32 if k in ("observations", "actions") else None) for k, v in arrays.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env_id", choices=ENVS)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0, help="reset seed of the first episode")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    arrays = demonstrations(args.env_id, args.episodes, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **arrays)
    ends = np.cumsum(arrays["episode_lengths"])
    returns = [arrays["rewards"][start:end].sum() for start, end in zip(ends - arrays["episode_lengths"], ends)]
    print(f"{args.out}: {args.episodes} episodes, lengths {arrays['episode_lengths'].tolist()}, "
          f"return {np.mean(returns):.1f} (min {np.min(returns):.1f})")


if __name__ == "__main__":
    main()
