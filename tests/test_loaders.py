"""Demonstrations from the release's pickles, Minari and D4RL, on datasets made here (nothing downloads)."""
from __future__ import annotations

import os
import pickle

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from ccil_rl.data.demos import validate_demonstrations
from ccil_rl.data.loaders import load_d4rl, load_minari, load_release_pickle
from ccil_rl.errors import DataError


def trajectories(n=3, obs_dim=3, act_dim=1, seed=0):
    rng = np.random.default_rng(seed)
    return [{"observations": rng.normal(size=(5 + i, obs_dim)).astype(np.float32),
             "actions": rng.uniform(-1, 1, size=(5 + i, act_dim)).astype(np.float32)} for i in range(n)]


def test_release_pickle_list_of_trajectories(tmp_path):
    trajs = trajectories()
    path = tmp_path / "demos.pkl"
    path.write_bytes(pickle.dumps(trajs))
    demos = load_release_pickle(path)
    validate_demonstrations(demos, obs_dim=3, action_dim=1)
    assert demos.shape[0] == sum(len(t["observations"]) - 1 for t in trajs)
    assert torch.equal(demos["observation"][:4], torch.as_tensor(trajs[0]["observations"][:4]))
    assert torch.equal(demos["next", "observation"][3], torch.as_tensor(trajs[0]["observations"][4]))


class Exploit:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


def test_release_pickle_refuses_code(tmp_path):
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps([{"observations": np.zeros((3, 2)), "actions": Exploit()}]))
    with pytest.raises(DataError, match="refusing to load 'posix.system'|refusing to load 'os.system'"):
        load_release_pickle(path)


@pytest.mark.parametrize("content,message", [
    (b"not a pickle", "not a readable pickle"),
    (pickle.dumps({"a": 1}), "expected a list of trajectory dicts"),
    (pickle.dumps([{"observations": np.zeros((3, 2))}]), "lacks actions"),
    (pickle.dumps([{"observations": np.zeros((3, 2)), "actions": np.zeros((2, 1))}]), "3 observations but 2 actions"),
])
def test_release_pickle_bad_content_is_one_line(tmp_path, content, message):
    path = tmp_path / "bad.pkl"
    path.write_bytes(content)
    with pytest.raises(DataError, match=message) as err:
        load_release_pickle(path)
    assert "\n" not in str(err.value)


def test_release_pickle_truncated_file(tmp_path):
    path = tmp_path / "cut.pkl"
    path.write_bytes(pickle.dumps(trajectories())[:-40])
    with pytest.raises(DataError, match="not a readable pickle"):
        load_release_pickle(path)


@pytest.fixture()
def minari_dataset(tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    rng = np.random.default_rng(0)
    buffers = []
    for e in range(3):
        steps = 5 + e
        buffers.append(EpisodeBuffer(
            id=e, observations=rng.normal(size=(steps + 1, 3)).astype(np.float32),
            actions=rng.uniform(-2, 2, (steps, 1)).astype(np.float32), rewards=rng.normal(size=steps),
            terminations=np.r_[np.zeros(steps - 1, bool), e == 1], truncations=np.r_[np.zeros(steps - 1, bool), e != 1],
            infos={}))
    minari.create_dataset_from_buffers(dataset_id="ccil/pendulum-test-v0", buffer=buffers,
                                       env=gym.make("Pendulum-v1"), data_format="hdf5")
    return buffers


def test_minari_dataset_becomes_validated_demonstrations(minari_dataset):
    demos = load_minari("ccil/pendulum-test-v0", num_episodes=2)
    validate_demonstrations(demos, obs_dim=3, action_dim=1, action_low=torch.tensor([-2.0]), action_high=torch.tensor([2.0]))
    assert demos["episode"].tolist() == [0] * 5 + [1] * 6
    assert torch.equal(demos["observation"][:5], torch.as_tensor(minari_dataset[0].observations[:5]))
    assert torch.equal(demos["next", "observation"][4], torch.as_tensor(minari_dataset[0].observations[5]))
    assert demos["next", "terminated"][10] and not demos["next", "truncated"][10]
    assert demos["next", "truncated"][4] and demos["next", "done"].sum() == 2


def test_missing_minari_dataset_says_what_to_do(tmp_path, monkeypatch):
    pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    with pytest.raises(DataError, match="minari download mujoco/hopper/expert-v0"):
        load_minari("mujoco/hopper/expert-v0")


def d4rl_cache(root, name="hopper-test-v0"):
    """A dataset in the layout TorchRL's D4RLExperienceReplay caches (TED memmap under root/name)."""
    obs = torch.arange(30, dtype=torch.float32).reshape(10, 3)
    done = torch.zeros(10, 1, dtype=torch.bool)
    done[3] = done[9] = True
    next_obs = torch.cat([obs[1:], torch.zeros(1, 3)])
    next_obs[done.squeeze()] = 0  # D4RL does not know the next observation at an episode's end
    td = TensorDict({"observation": obs, "action": torch.zeros(10, 2),
                     "next": {"observation": next_obs, "reward": torch.ones(10, 1), "done": done,
                              "terminated": done.clone(), "truncated": torch.zeros(10, 1, dtype=torch.bool)}},
                    batch_size=[10])
    td.memmap(root / name)
    return td


def test_d4rl_cache_drops_the_unknown_last_transitions(tmp_path):
    d4rl_cache(tmp_path)
    demos = load_d4rl("hopper-test-v0", root=str(tmp_path))
    validate_demonstrations(demos, obs_dim=3, action_dim=2)
    assert demos.shape[0] == 8 and demos["episode"].tolist() == [0, 0, 0, 1, 1, 1, 1, 1]
    assert (demos["next", "observation"].abs().sum(-1) > 0).all()
    assert demos["next", "done"].squeeze().tolist() == [False, False, True] + [False] * 4 + [True]
    assert load_d4rl("hopper-test-v0", root=str(tmp_path), num_episodes=1).shape[0] == 3


def test_missing_d4rl_dataset_is_one_line(tmp_path):
    with pytest.raises(DataError, match="'not-a-dataset-v0' is not cached"):
        load_d4rl("not-a-dataset-v0", root=str(tmp_path))
