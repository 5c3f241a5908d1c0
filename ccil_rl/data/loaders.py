"""Demonstrations from other sources: the authors' release pickles, Minari and D4RL datasets.

Everything comes out as the flat TED layout of :mod:`ccil_rl.data.demos` (with an ``episode`` id), ready for
:func:`~ccil_rl.data.demos.validate_demonstrations`. Nothing here downloads on its own behalf: Minari and D4RL
go through Minari's API and TorchRL's D4RL dataset class, and a dataset that is neither cached nor reachable is a one-line
:class:`DataError` saying what to do.
"""
from __future__ import annotations

import contextlib
import io
import os
import pickle
from pathlib import Path
from typing import Iterator

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from ccil_rl.data.demos import from_trajectories
from ccil_rl.errors import DataError

_SAFE_GLOBALS = {
    ("builtins", "dict"), ("builtins", "list"), ("builtins", "tuple"), ("builtins", "set"),
    ("builtins", "frozenset"), ("builtins", "int"), ("builtins", "float"), ("builtins", "str"),
    ("builtins", "bool"), ("builtins", "bytes"), ("collections", "OrderedDict"),
    ("numpy", "ndarray"), ("numpy", "dtype"), ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"), ("numpy", "float32"), ("numpy", "float64"), ("numpy", "int64"),
}


class _PlainDataUnpickler(pickle.Unpickler):
    """An unpickler that builds only containers, numbers, strings and numpy arrays; it runs no code."""

    def find_class(self, module: str, name: str):
        if (module, name) not in _SAFE_GLOBALS:
            raise DataError(f"release pickle: refusing to load '{module}.{name}' (only plain containers and numpy arrays are accepted)")
        return super().find_class(module, name)


def load_release_pickle(path: str | os.PathLike) -> TensorDict:
    """The authors' release format: a list of trajectories ``{"observations": [T, d], "actions": [T, a], ...}``
    (or one dict of concatenated arrays with ``episode_lengths``), read without executing pickle code."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"data.path: '{path}' does not exist")
    try:
        data = _PlainDataUnpickler(io.BytesIO(path.read_bytes())).load()
    except DataError:
        raise
    except Exception as err:  # truncated or not a pickle at all
        raise DataError(f"data.path: '{path}' is not a readable pickle ({type(err).__name__}: {err})") from None
    if isinstance(data, dict) and "episode_lengths" in data:
        return from_trajectories(data["observations"], data["actions"], data["episode_lengths"], source=str(path))
    if not isinstance(data, (list, tuple)) or not data or not all(isinstance(t, dict) for t in data):
        raise DataError(f"data.path: '{path}' holds {type(data).__name__}; expected a list of trajectory dicts")
    for i, traj in enumerate(data):
        missing = {"observations", "actions"} - set(traj)
        if missing:
            raise DataError(f"data.path: trajectory {i} of '{path}' lacks {', '.join(sorted(missing))}")
    obs = np.concatenate([np.asarray(t["observations"]) for t in data])
    act = np.concatenate([np.asarray(t["actions"]) for t in data])
    lengths = np.asarray([len(t["observations"]) for t in data])
    if any(len(t["actions"]) != len(t["observations"]) for t in data):
        bad = next(i for i, t in enumerate(data) if len(t["actions"]) != len(t["observations"]))
        raise DataError(f"data.path: trajectory {bad} of '{path}' has {len(data[bad]['observations'])} observations "
                        f"but {len(data[bad]['actions'])} actions")
    return from_trajectories(obs, act, lengths, source=str(path))


def _episodes_from_done(td: TensorDictBase) -> torch.Tensor:
    done = td.get(("next", "done")).reshape(-1).long()
    return torch.cumsum(done, 0) - done


def _ted_demos(td: TensorDictBase, num_episodes: int | None, *, drop_done_transitions: bool) -> TensorDict:
    """Our demo layout from a TorchRL dataset's TED storage, keeping the first ``num_episodes`` episodes.

    ``drop_done_transitions`` removes each episode's last transition and ends the episode one step earlier:
    D4RL has no next observation there (TorchRL fills it with zeros), and a model must not learn from it.
    """
    td = td.to_tensordict() if not isinstance(td, TensorDict) else td
    episode = td.get("episode").reshape(-1).long() if "episode" in td.keys() else _episodes_from_done(td)
    keep = torch.ones(td.shape[0], dtype=torch.bool)
    if drop_done_transitions:
        keep = ~td.get(("next", "done")).reshape(-1)
    out = TensorDict({
        "observation": td["observation"].float(),
        "action": td["action"].float(),
        "episode": episode,
        "next": {
            "observation": td["next", "observation"].float(),
            "reward": td["next", "reward"].float().reshape(-1, 1),
            "terminated": td["next", "terminated"].bool().reshape(-1, 1),
            "truncated": td["next", "truncated"].bool().reshape(-1, 1),
        },
    }, batch_size=td.shape[:1])[keep]
    ids = out["episode"]
    ends = torch.ones_like(ids, dtype=torch.bool)
    ends[:-1] = ids[1:] != ids[:-1]
    out["next", "truncated"] = out["next", "truncated"] | (ends.unsqueeze(-1) & ~out["next", "terminated"])
    out["next", "done"] = out["next", "terminated"] | out["next", "truncated"]
    _, out["episode"] = torch.unique_consecutive(ids, return_inverse=True)
    if num_episodes is not None:
        out = out[out["episode"] < num_episodes]
    if out.shape[0] == 0:
        raise DataError("dataset: no transitions left after selecting episodes")
    return out


@contextlib.contextmanager
def _minari_root(root: str | os.PathLike | None) -> Iterator[str]:
    """``$MINARI_DATASETS_PATH`` set to ``root`` while Minari reads (left as it is for None); yields the folder."""
    previous = os.environ.get("MINARI_DATASETS_PATH")
    if root is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield os.environ.get("MINARI_DATASETS_PATH", "~/.minari/datasets")
    finally:
        if root is not None:
            if previous is None:
                os.environ.pop("MINARI_DATASETS_PATH")
            else:
                os.environ["MINARI_DATASETS_PATH"] = previous


def open_minari(dataset_id: str, *, root: str | os.PathLike | None = None, download: bool = False):
    """The ``minari.MinariDataset`` ``dataset_id`` from the datasets folder ``root`` (None:
    ``$MINARI_DATASETS_PATH``, default ``~/.minari/datasets``); ``download=True`` lets Minari fetch it there."""
    try:
        import minari
    except ImportError as err:
        raise DataError(f"data.source=minari needs the minari package: pip install minari h5py ({err})") from None
    with _minari_root(root) as where:
        try:
            if download:
                minari.download_dataset(dataset_id)
            return minari.load_dataset(dataset_id)
        except Exception as err:
            raise DataError(
                f"data.dataset_id: Minari dataset '{dataset_id}' could not be loaded from {where} ({type(err).__name__}); "
                f"run `minari download {dataset_id}` where there is internet and copy it there"
            ) from None


def minari_env_spec(dataset_id: str, *, root: str | os.PathLike | None = None):
    """The ``gymnasium`` ``EnvSpec`` a Minari dataset recorded of the env it came from (None: it recorded none)."""
    return open_minari(dataset_id, root=root).env_spec


def check_minari_spaces(dataset_id: str, *, obs_dim: int, action_dim: int, action_low: torch.Tensor,
                        action_high: torch.Tensor, observation_low: torch.Tensor | None = None,
                        observation_high: torch.Tensor | None = None, root: str | os.PathLike | None = None) -> None:
    """A one-line :class:`DataError` naming both spaces when the observation or action space a Minari dataset
    recorded differs from the task's in shape or bounds (observation bounds only where the task declares them)."""
    dataset = open_minari(dataset_id, root=root)
    wanted = {"observation": ((obs_dim,), observation_low, observation_high),
              "action": ((action_dim,), action_low, action_high)}
    for role, space in (("observation", dataset.observation_space), ("action", dataset.action_space)):
        shape, low, high = wanted[role]
        env_space = f"shape is {shape}" if low is None else f"space is {gym.spaces.Box(low.numpy(), high.numpy())}"
        recorded = getattr(space, "shape", None)
        same = recorded == shape and (low is None or (
            torch.equal(torch.as_tensor(space.low, dtype=torch.float32), low)
            and torch.equal(torch.as_tensor(space.high, dtype=torch.float32), high)))
        if not same:
            raise DataError(f"data.dataset_id: Minari dataset '{dataset_id}' records the {role} space {space}, but "
                            f"the env's {role} {env_space}")


def load_minari(dataset_id: str, *, num_episodes: int | None = None, download: bool = False,
                root: str | os.PathLike | None = None) -> TensorDict:
    """The first ``num_episodes`` episodes of a Minari dataset (e.g. ``mujoco/hopper/expert-v0``) in the datasets
    folder ``root`` (:func:`open_minari`).

    Episodes are read with Minari's own API: TorchRL 0.15's ``MinariExperienceReplay`` conversion returned all-zero
    observations for datasets written by minari 0.5, which would train silently on nothing.
    """
    dataset = open_minari(dataset_id, root=root, download=download)
    episodes = []
    for i, ep in enumerate(dataset.iterate_episodes()):
        if num_episodes is not None and i >= num_episodes:
            break
        obs = torch.as_tensor(np.asarray(ep.observations), dtype=torch.float32)
        if obs.ndim != 2:
            raise DataError(f"data.dataset_id: Minari episode {i} has observations of shape {tuple(obs.shape)}; "
                            "only flat vector observations are supported")
        steps = obs.shape[0] - 1
        terminated = torch.as_tensor(np.asarray(ep.terminations), dtype=torch.bool).reshape(-1, 1)
        truncated = torch.as_tensor(np.asarray(ep.truncations), dtype=torch.bool).reshape(-1, 1)
        truncated[-1] |= ~terminated[-1]
        episodes.append(TensorDict({
            "observation": obs[:-1],
            "action": torch.as_tensor(np.asarray(ep.actions), dtype=torch.float32).reshape(steps, -1),
            "episode": torch.full((steps,), i, dtype=torch.long),
            "next": {"observation": obs[1:],
                     "reward": torch.as_tensor(np.asarray(ep.rewards), dtype=torch.float32).reshape(-1, 1),
                     "terminated": terminated, "truncated": truncated, "done": terminated | truncated},
        }, batch_size=[steps]))
    if not episodes:
        raise DataError(f"data.dataset_id: Minari dataset '{dataset_id}' has no episodes")
    return torch.cat(episodes)


def load_d4rl(dataset_id: str, *, num_episodes: int | None = None, root: str | None = None) -> TensorDict:
    """A D4RL dataset (e.g. ``hopper-expert-v2``) through ``D4RLExperienceReplay``; cached data are used as is,
    otherwise TorchRL downloads the HDF5 file directly (no d4rl package needed)."""
    from torchrl.data.datasets import D4RLExperienceReplay

    try:
        replay = D4RLExperienceReplay(dataset_id, batch_size=1, root=root, direct_download=True, download=True)
    except Exception as err:
        raise DataError(
            f"data.dataset_id: D4RL dataset '{dataset_id}' is not cached under {root or '~/.cache/torchrl/d4rl'} "
            f"and could not be downloaded ({type(err).__name__}); run once where there is internet, then copy the cache"
        ) from None
    return _ted_demos(replay[:], num_episodes, drop_done_transitions=True)
