"""The catalogue of bad inputs: each case builds its input and names the config overrides that feed it in.

Used by ``tests/test_bad_inputs.py`` (every case must fail with exactly one line naming the field) and by
``scripts/error_table.py``, which writes ``docs/errors.md`` from the messages the cases really produce.
"""
from __future__ import annotations

import pickle
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from ccil_rl.data.demos import save_demonstrations


def _trajectory_npz(path: Path, *, obs=None, act=None, lengths=(10, 10), obs_dim=3) -> str:
    rng = np.random.default_rng(0)
    n = int(sum(lengths))
    obs = rng.normal(size=(n, obs_dim)).astype(np.float32) if obs is None else obs
    act = rng.uniform(-1, 1, size=(n, 1)).astype(np.float32) if act is None else act
    np.savez(path, observations=obs, actions=act, episode_lengths=np.asarray(lengths))
    return str(path)


def _nan(tmp: Path) -> list[str]:
    obs = np.random.default_rng(0).normal(size=(20, 3)).astype(np.float32)
    obs[3, 1] = np.nan
    return ["data=npz", f"data.path={_trajectory_npz(tmp / 'nan.npz', obs=obs)}"]


def _length_mismatch(tmp: Path) -> list[str]:
    act = np.zeros((19, 1), np.float32)
    return ["data=npz", f"data.path={_trajectory_npz(tmp / 'short.npz', act=act)}"]


def _wrong_dim(tmp: Path) -> list[str]:
    return ["data=npz", f"data.path={_trajectory_npz(tmp / 'dim.npz', obs_dim=5)}"]


def _empty(tmp: Path) -> list[str]:
    path = tmp / "empty.npz"
    np.savez(path, observations=np.zeros((0, 3), np.float32), actions=np.zeros((0, 1), np.float32),
             episode_lengths=np.zeros(0, np.int64))
    return ["data=npz", f"data.path={path}"]


def _one_step(tmp: Path) -> list[str]:
    return ["data=npz", f"data.path={_trajectory_npz(tmp / 'one.npz', lengths=(1, 19))}"]


def _text_obs(tmp: Path) -> list[str]:
    obs = np.full((20, 3), "0.5")
    return ["data=npz", f"data.path={_trajectory_npz(tmp / 'text.npz', obs=obs)}"]


def _missing_key(tmp: Path) -> list[str]:
    path = tmp / "nokey.npz"
    np.savez(path, observations=np.zeros((20, 3), np.float32), actions=np.zeros((20, 1), np.float32))
    return ["data=npz", f"data.path={path}"]


def _action_out_of_box(tmp: Path) -> list[str]:
    act = np.full((20, 1), 7.5, np.float32)
    return ["data=npz", f"data.path={_trajectory_npz(tmp / 'box.npz', act=act)}"]


def _across_boundary(tmp: Path) -> list[str]:
    from ccil_rl.data.demos import from_trajectories

    demos = from_trajectories(np.random.default_rng(0).normal(size=(20, 3)).astype(np.float32),
                              np.zeros((20, 1), np.float32), np.array([10, 10]))
    demos["next", "done"][8] = False  # episode 0 no longer ends where episode 1 starts
    demos["next", "truncated"][8] = False
    return ["data=npz", f"data.path={save_demonstrations(demos, tmp / 'boundary.npz')}"]


def _corrupted(tmp: Path) -> list[str]:
    good = Path(_trajectory_npz(tmp / "good.npz"))
    path = tmp / "cut.npz"
    path.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    return ["data=npz", f"data.path={path}"]


def _pickle_with_code(tmp: Path) -> list[str]:
    class Exploit:
        def __reduce__(self):
            import os
            return (os.system, ("echo pwned",))

    path = tmp / "evil.pkl"
    path.write_bytes(pickle.dumps([{"observations": np.zeros((3, 3)), "actions": Exploit()}]))
    return ["data=release_pickle", f"data.path={path}"]


def _unwritable_dir(tmp: Path) -> list[str]:
    blocker = tmp / "a_file"
    blocker.write_text("not a folder")
    return [f"hydra.run.dir={blocker / 'run'}"]


def _gym_npz(tmp: Path, name: str, *, obs_dim: int = 3, speed: float = 0.0, boundaries: bool = True) -> str:
    """Demonstrations for Pendulum-v1 (observation cos, sin, speed in [-8, 8]; torque in [-2, 2])."""
    angle = np.linspace(0, 1, 20, dtype=np.float32)
    obs = np.stack([np.cos(angle), np.sin(angle), np.full(20, speed, np.float32)], -1)
    obs = np.concatenate([obs, np.zeros((20, obs_dim - 3), np.float32)], -1) if obs_dim > 3 else obs
    if boundaries:
        return _trajectory_npz(tmp / name, obs=obs, obs_dim=obs_dim)
    path = tmp / name
    np.savez(path, observation=obs[:-1], action=np.zeros((19, 1), np.float32), episode=np.zeros(19, np.int64),
             next_observation=obs[1:], next_reward=np.zeros((19, 1), np.float32),
             **{f"next_{k}": np.zeros((19, 1), bool) for k in ("done", "terminated", "truncated")})
    return str(path)


def _gym(*overrides: str, env: str = "task.env_id=Pendulum-v1") -> list[str]:
    return ["task=gym", env, *overrides]


def _gym_obs_dim(tmp: Path) -> list[str]:
    return _gym("data=npz", f"data.path={_gym_npz(tmp, 'five.npz', obs_dim=5)}")


def _gym_obs_bounds(tmp: Path) -> list[str]:
    return _gym("data=npz", f"data.path={_gym_npz(tmp, 'fast.npz', speed=20.0)}")


def _gym_no_boundaries(tmp: Path) -> list[str]:
    return _gym("data=npz", f"data.path={_gym_npz(tmp, 'stream.npz', boundaries=False)}")


def _minari_pendulum(tmp: Path, *, env_id: str | None, action_high: float = 2.0) -> list[str]:
    pytest.importorskip("minari")
    import gymnasium as gym
    from gym_envs import pendulum_controller, rollouts, write_minari

    episodes = rollouts(lambda: gym.make("Pendulum-v1"), pendulum_controller, 2, 10)
    spaces = {} if env_id else {"observation_space": gym.make("Pendulum-v1").observation_space,
                                "action_space": gym.spaces.Box(-action_high, action_high, (1,), np.float32)}
    write_minari(episodes, "test/pendulum/spaces-v0", tmp / "minari", env_id=env_id, **spaces)
    return ["task=gym", "data=minari", "data.dataset_id=test/pendulum/spaces-v0", f"data.root={tmp / 'minari'}"]


def _minari_without_env_spec(tmp: Path) -> list[str]:
    return _minari_pendulum(tmp, env_id=None)


def _minari_other_action_space(tmp: Path) -> list[str]:
    return ["task.env_id=Pendulum-v1", *_minari_pendulum(tmp, env_id=None, action_high=1.0)]


def _const(*overrides: str) -> Callable[[Path], list[str]]:
    return lambda tmp: list(overrides)


# name -> (what is wrong, how to build it, the field the one-line error must name)
CASES: dict[str, tuple[str, Callable[[Path], list[str]], str]] = {
    "unknown_task": ("unknown task name", _const("task.name=nope"), "task.name"),
    "negative_epochs": ("negative epochs", _const("dynamics.epochs=-1"), "dynamics.epochs"),
    "negative_std_eps": ("a negative std offset", _const("policy.obs_std_eps=-1e-3"), "policy.obs_std_eps"),
    "negative_epsilon": ("ε_rej < 0", _const("labels.max_distance=-0.1"), "labels.max_distance"),
    "quantile_outside": ("error quantile outside [0, 1]", _const("labels.error_quantile=1.5"), "labels.error_quantile"),
    "bad_choice": ("unknown label mode", _const("labels.mode=sideways"), "labels.mode"),
    "unknown_continuity": ("unknown continuity option", _const("dynamics.continuity.name=smooth"), "dynamics.continuity.name"),
    "unknown_continuity_setting": ("a setting no continuity option has", _const("+dynamics.continuity.cpa=1.5"),
                                   "dynamics.continuity.cpa"),
    "text_lipschitz": ("a Lipschitz target given as text", _const("dynamics.continuity.lipschitz=abc"),
                       "dynamics.continuity.lipschitz"),
    "negative_cap": ("a negative spectral cap", _const("dynamics=spectral", "dynamics.continuity.cap=-1"),
                     "dynamics.continuity.cap"),
    "penalty_fraction_above_one": ("a penalty on more than the whole batch", _const("dynamics.continuity.fraction=1.5"),
                                   "dynamics.continuity.fraction"),
    "negative_slack_cost": ("a negative slack cost", _const("dynamics=slack", "dynamics.continuity.cost=-0.1"),
                            "dynamics.continuity.cost"),
    "slack_penalty_not_per_sample": ("the slack's penalty a spectral cap", _const(
        "dynamics=slack", "dynamics.continuity.penalty.name=spectral"), "dynamics.continuity.penalty.name"),
    "no_candidates": ("model selection with an empty grid", _const(
        "dynamics.selection.mode=bound", "dynamics.selection.include_unconstrained=false",
        "dynamics.selection.lipschitz=[]"), "dynamics.selection"),
    "retrain_uncapped": ("retraining the chosen model when the candidates were not capped", _const(
        "dynamics.selection.mode=bound", "dynamics.selection.retrain=true"), "dynamics.selection.retrain"),
    "npz_without_path": ("data=npz without a path", _const("data=npz"), "data.path"),
    "dataset_without_id": ("data=minari without a dataset id", _const("data=minari"), "data.dataset_id"),
    "missing_file": ("a data file that does not exist", _const("data=npz", "data.path=/nonexistent/demos.npz"), "data.path"),
    "corrupted_file": ("a truncated npz file", _corrupted, "data.path"),
    "missing_key": ("an npz without episode_lengths", _missing_key, "data.path"),
    "non_finite": ("NaN in the observations", _nan, "observation"),
    "length_mismatch": ("20 observations, 19 actions", _length_mismatch, "observations"),
    "wrong_dimension": ("5-dim observations for a 3-dim task", _wrong_dim, "observation"),
    "empty": ("no trajectories", _empty, "empty.npz"),
    "one_step": ("a one-step trajectory", _one_step, "episode_lengths"),
    "text_dtype": ("observations stored as text", _text_obs, "observations"),
    "action_outside": ("actions outside the action box", _action_out_of_box, "action"),
    "across_boundary": ("a transition across an episode boundary", _across_boundary, "episode"),
    "pickle_with_code": ("a release pickle that would run code", _pickle_with_code, "release pickle"),
    "minari_missing": ("a Minari dataset that is not there", _const("data=minari", "data.dataset_id=nope/none-v0"), "data.dataset_id"),
    "d4rl_missing": ("a D4RL dataset neither cached nor reachable", _const("data=d4rl", "data.dataset_id=not-a-dataset-v0", "data.root=/nonexistent/d4rl"), "data.dataset_id"),
    "unwritable_run_dir": ("a run folder that cannot be created", _unwritable_dir, "hydra.run.dir"),
    "paper_data_other_task": ("data=d4rl_paper for a task without paper data", _const("data=d4rl_paper"), "data.source=d4rl_paper"),
    "checkpoint_every_zero": ("checkpoints every 0 steps", _const("checkpoint_every=0"), "checkpoint_every"),
    "perturbation_above_one": ("a perturbation size above 1", _const("robustness.levels=[0.1,1.5]"), "robustness.levels"),
    "negative_kick": ("a negative kick size", _const("robustness.kick_levels=[-1.0]"), "robustness.kick_levels"),
    "gym_without_env": ("task=gym with neither an env id nor an entry point", _const("task=gym"), "task.env_id"),
    "gym_unknown_env": ("an env id gymnasium does not know", _const("task=gym", "task.env_id=NoSuchEnv-v0"), "task.env_id"),
    "gym_entry_point_missing": ("an entry point that does not import", _const(
        "task=gym", "task.entry_point=no_such_module:make_env"), "task.entry_point"),
    "gym_entry_point_not_env": ("an entry point that returns no env", _const(
        "task=gym", "task.entry_point=gym_envs:not_an_env", "task.max_episode_steps=10"), "task.entry_point"),
    "gym_discrete_actions": ("an env with discrete actions", _const("task=gym", "task.env_id=CartPole-v1"), "task.env_id"),
    "gym_no_time_limit": ("an env without a time limit and no task.max_episode_steps", _const(
        "task=gym", "task.entry_point=gym_envs:make_point_reach"), "task.max_episode_steps"),
    "gym_success_key_missing": ("a success key the env's info does not hold", _const(
        "task=gym", "task.env_id=Pendulum-v1", "task.success_key=is_success"), "task.success_key"),
    "gym_field_for_registered_task": ("an env id for a registered task", _const("task.env_id=Pendulum-v1"), "task.env_id"),
    "actuation_noise_off_the_drones": ("task.actuation_noise_rpm for a task without an actuation noise",
                                       _const("task.actuation_noise_rpm=100"), "task.actuation_noise_rpm"),
    "mujoco_model_off_mujoco": ("task.mujoco_model for a task without MuJoCo model files",
                                _const("task.mujoco_model=d4rl"), "task.mujoco_model"),
    "progress_left_out_off_the_drones": ("task.observe_progress=false for a task without an episode progress",
                                         _const("task.observe_progress=false"), "task.observe_progress"),
    "gym_without_expert": ("data=expert for an env without an expert", _const("task=gym", "task.env_id=Pendulum-v1"),
                           "data.source"),
    "gym_observation_shape": ("5-dim observations for a 3-dim env", _gym_obs_dim, "observation"),
    "gym_observation_bounds": ("observations outside the env's observation box", _gym_obs_bounds, "observation"),
    "gym_no_episode_boundaries": ("a transition file without episode boundaries", _gym_no_boundaries, "data.path"),
    "minari_other_action_space": ("a Minari dataset recording another action space than the env's",
                                  _minari_other_action_space, "data.dataset_id"),
    "minari_without_env_spec": ("data=minari with a dataset that records no env, and no task.env_id",
                                _minari_without_env_spec, "task.env_id"),
}
