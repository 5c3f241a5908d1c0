"""Expert demonstrations in TorchRL's TED layout: collection, validation, save/load and npz import.

A demonstration set is a flat TensorDict of transitions with the keys ``observation``, ``action``,
``episode`` (the trajectory id) and ``("next", observation|reward|done|terminated|truncated)``.
No transition crosses an episode boundary: each episode's last transition has ``("next", "done")`` set.
"""
from __future__ import annotations

import hashlib
import os
import sys
import zipfile
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from ccil_rl.artifacts import atomic_path
from ccil_rl.errors import DataError

NEXT_KEYS = ("observation", "reward", "done", "terminated", "truncated")


@torch.no_grad()
def collect_demonstrations(
    env: EnvBase,
    policy: TensorDictModuleBase,
    num_episodes: int,
    max_steps: int,
    *,
    success_fn: Callable[[TensorDictBase], torch.Tensor] | None = None,
    only_successful: bool = False,
    max_attempts: int = 10,
) -> TensorDict:
    """Roll ``policy`` in a batched ``env`` until ``num_episodes`` episodes are collected, as flat TED.

    Each row of the batched env is one episode; steps after an episode's first ``done`` are dropped.
    With ``only_successful``, episodes for which ``success_fn(episode_rollout)`` is False are discarded
    and more are rolled out (at most ``max_attempts`` batches).
    """
    episodes: list[TensorDict] = []
    for _ in range(max_attempts):
        rollout = env.rollout(max_steps, policy, break_when_any_done=False)
        keep = torch.ones(rollout.shape[0], dtype=torch.bool)
        if only_successful:
            if success_fn is None:
                raise ValueError("only_successful needs a success_fn")
            keep = success_fn(rollout).reshape(-1).bool()
        for row in torch.nonzero(keep).flatten().tolist():
            episodes.append(_first_episode(rollout[row]))
            if len(episodes) == num_episodes:
                return _concatenate_episodes(episodes)
    raise DataError(
        f"demonstrations: collected {len(episodes)} successful episodes of the {num_episodes} asked for"
    )


def collect_in_chunks(
    make_env: Callable[[int, int], EnvBase],
    policy: TensorDictModuleBase,
    num_episodes: int,
    max_steps: int,
    *,
    seed: int,
    chunk_episodes: int,
    progress: bool = False,
    **kwargs,
) -> TensorDict:
    """:func:`collect_demonstrations` of ``num_episodes`` episodes, ``chunk_episodes`` at a time, so that memory
    holds the demonstrations and one chunk's rollout rather than the rollout of all of them.

    Chunk ``k`` is rolled out in ``make_env(n_k, seed + k · chunk_episodes)``: one chunk is exactly the one-shot
    collection, and where an env seeds its row ``i`` with ``seed + i`` (gymnasium vector envs) every row gets the
    seed it would get in one env. ``kwargs`` go to :func:`collect_demonstrations`; episode ids run on across chunks.
    The chunks are copied into one preallocated set of ``num_episodes × max_steps`` rows, trimmed at the end.
    """
    if chunk_episodes < 1:
        raise ValueError(f"chunk_episodes must be >= 1, got {chunk_episodes}")
    starts = range(0, num_episodes, chunk_episodes)
    out, filled = None, 0
    for k, start in enumerate(starts):
        count = min(chunk_episodes, num_episodes - start)
        env = make_env(count, seed + start)
        chunk = collect_demonstrations(env, policy, count, max_steps, **kwargs)
        env.close()
        if len(starts) == 1:
            return chunk
        chunk["episode"] += start
        if out is None:
            out = chunk[:1].expand(num_episodes * max_steps).clone()
        out[filled:filled + chunk.shape[0]] = chunk
        filled += chunk.shape[0]
        del chunk
        if progress:
            print(f"[demonstrations] {start + count}/{num_episodes} episodes ({filled / 1e6:.1f} M transitions)",
                  file=sys.stderr, flush=True)
    return out[:filled]


def _first_episode(row: TensorDictBase) -> TensorDict:
    done = row.get(("next", "done")).reshape(-1)
    ends = torch.nonzero(done).flatten()
    length = int(ends[0]) + 1 if len(ends) else row.shape[0]
    episode = row[:length]
    terminated = episode.get(("next", "terminated")).clone()
    truncated = episode.get(("next", "truncated"), torch.zeros_like(terminated)).clone()
    # the episode ends here for the learner even when only the rollout's length stopped it
    truncated[-1] |= ~terminated[-1]
    return TensorDict(
        {
            "observation": episode["observation"],
            "action": episode["action"],
            "next": {
                "observation": episode["next", "observation"],
                "reward": episode["next", "reward"],
                "terminated": terminated,
                "truncated": truncated,
                "done": terminated | truncated,
            },
        },
        batch_size=[length],
    )


def _concatenate_episodes(episodes: list[TensorDict]) -> TensorDict:
    for i, ep in enumerate(episodes):
        ep["episode"] = torch.full((ep.shape[0],), i, dtype=torch.int64)
    return torch.cat(episodes, dim=0)


def from_trajectories(
    observations: np.ndarray | torch.Tensor,
    actions: np.ndarray | torch.Tensor,
    episode_lengths: np.ndarray | torch.Tensor,
    *,
    rewards: np.ndarray | torch.Tensor | None = None,
    terminals: np.ndarray | torch.Tensor | None = None,
    source: str = "demonstrations",
) -> TensorDict:
    """Build TED transitions ``(obs[:-1], act[:-1], obs[1:])`` per trajectory from concatenated arrays.

    This is the format of the paper's released data (see ``data/d4rl/README.md``): all trajectories
    concatenated, with their lengths. A trajectory of length T gives T − 1 transitions.
    """
    obs = _as_float_tensor(observations, f"{source}.observations")
    act = _as_float_tensor(actions, f"{source}.actions")
    lengths = torch.as_tensor(np.asarray(episode_lengths)).reshape(-1)
    if lengths.dtype.is_floating_point or lengths.dtype == torch.bool:
        raise DataError(f"{source}.episode_lengths: expected integers, got {lengths.dtype}")
    if obs.ndim != 2 or act.ndim != 2:
        raise DataError(
            f"{source}: expected observations [N, obs_dim] and actions [N, act_dim], "
            f"got {tuple(obs.shape)} and {tuple(act.shape)}"
        )
    if obs.shape[0] != act.shape[0]:
        raise DataError(
            f"{source}: observations have {obs.shape[0]} rows but actions have {act.shape[0]}"
        )
    if len(lengths) == 0 or obs.shape[0] == 0:
        raise DataError(f"{source}: no trajectories")
    if (lengths < 2).any():
        bad = int(torch.nonzero(lengths < 2)[0])
        raise DataError(
            f"{source}.episode_lengths: trajectory {bad} has {int(lengths[bad])} step(s); at least 2 are needed for a transition"
        )
    if int(lengths.sum()) != obs.shape[0]:
        raise DataError(
            f"{source}.episode_lengths: they sum to {int(lengths.sum())} but there are {obs.shape[0]} observations"
        )
    starts = torch.cumsum(lengths, 0) - lengths
    episode = torch.repeat_interleave(torch.arange(len(lengths)), lengths)
    is_last = torch.zeros(obs.shape[0], dtype=torch.bool)
    is_last[starts + lengths - 1] = True
    idx = torch.nonzero(~is_last).flatten()
    n = len(idx)
    last_transition = torch.zeros(n, 1, dtype=torch.bool)
    last_transition[torch.cumsum(lengths - 1, 0) - 1] = True
    terminated = torch.zeros(n, 1, dtype=torch.bool)
    if terminals is not None:
        term = torch.as_tensor(np.asarray(terminals)).reshape(-1).bool()
        terminated = term[idx + 1].reshape(n, 1) & last_transition
    td = TensorDict(
        {
            "observation": obs[idx],
            "action": act[idx],
            "episode": episode[idx],
            "next": {
                "observation": obs[idx + 1],
                "reward": (
                    _as_float_tensor(rewards, f"{source}.rewards").reshape(-1)[idx].reshape(n, 1)
                    if rewards is not None
                    else torch.full((n, 1), float("nan"))
                ),
                "terminated": terminated,
                "truncated": last_transition & ~terminated,
                "done": last_transition.clone(),
            },
        },
        batch_size=[n],
    )
    return td


def _as_float_tensor(array, field: str) -> torch.Tensor:
    arr = np.asarray(array)
    if arr.dtype.kind not in "fiu":
        raise DataError(f"{field}: expected a numeric array, got dtype {arr.dtype}")
    return torch.as_tensor(arr.astype(np.float32, copy=False))


def validate_demonstrations(
    td: TensorDictBase,
    *,
    obs_dim: int | None = None,
    action_dim: int | None = None,
    action_low: torch.Tensor | float | None = None,
    action_high: torch.Tensor | float | None = None,
    observation_low: torch.Tensor | None = None,
    observation_high: torch.Tensor | None = None,
    source: str = "demonstrations",
) -> TensorDictBase:
    """Check a TED demonstration set; raise :class:`DataError` naming the first problem found. The bounds, where
    given, are the env's action and observation boxes (±inf where unbounded)."""
    for key in ("observation", "action", ("next", "observation"), ("next", "done"), "episode"):
        if key not in td.keys(True):
            name = key if isinstance(key, str) else ".".join(key)
            raise DataError(f"{source}: missing key '{name}'")
    if td.batch_dims != 1 or td.shape[0] == 0:
        raise DataError(f"{source}: expected a non-empty flat batch of transitions, got shape {tuple(td.shape)}")
    for key in ("observation", "action", ("next", "observation")):
        value = td.get(key)
        name = key if isinstance(key, str) else ".".join(key)
        if not value.dtype.is_floating_point:
            raise DataError(f"{source}.{name}: expected floating point values, got {value.dtype}")
        if value.ndim != 2:
            raise DataError(f"{source}.{name}: expected shape [N, dim], got {tuple(value.shape)}")
        if not torch.isfinite(value).all():
            row = int(torch.nonzero(~torch.isfinite(value).all(-1))[0])
            raise DataError(f"{source}.{name}: non-finite value at transition {row}")
    if obs_dim is not None and td["observation"].shape[-1] != obs_dim:
        raise DataError(f"{source}.observation: expected dimension {obs_dim} for this task, got {td['observation'].shape[-1]}")
    if action_dim is not None and td["action"].shape[-1] != action_dim:
        raise DataError(f"{source}.action: expected dimension {action_dim} for this task, got {td['action'].shape[-1]}")
    if td["next", "observation"].shape != td["observation"].shape:
        raise DataError(f"{source}.next.observation: shape {tuple(td['next', 'observation'].shape)} differs from observation {tuple(td['observation'].shape)}")
    action = td["action"]
    tol = 1e-5
    if action_low is not None and (action < torch.as_tensor(action_low) - tol).any():
        row = int(torch.nonzero((action < torch.as_tensor(action_low) - tol).any(-1))[0])
        raise DataError(f"{source}.action: transition {row} is below the action space's lower bound")
    if action_high is not None and (action > torch.as_tensor(action_high) + tol).any():
        row = int(torch.nonzero((action > torch.as_tensor(action_high) + tol).any(-1))[0])
        raise DataError(f"{source}.action: transition {row} is above the action space's upper bound")
    if observation_low is not None and observation_high is not None:
        observation = torch.cat((td["observation"], td["next", "observation"]))
        outside = (observation < observation_low - tol) | (observation > observation_high + tol)
        if outside.any():
            row, dim = (int(i) for i in torch.nonzero(outside)[0])
            raise DataError(f"{source}.observation: value {float(observation[row, dim]):.4g} in dimension {dim} lies "
                            f"outside the env's observation box [{float(observation_low[dim]):.4g}, "
                            f"{float(observation_high[dim]):.4g}]")
    episode = td["episode"].reshape(-1)
    done = td["next", "done"].reshape(-1).bool()
    if not done.any() and episode.unique().numel() == 1:
        raise DataError(f"{source}: no episode boundaries (no transition has next.done set); mark each episode's "
                        "last transition, or store trajectories with episode_lengths")
    changes = episode[1:] != episode[:-1]
    if (changes & ~done[:-1]).any():
        row = int(torch.nonzero(changes & ~done[:-1])[0])
        raise DataError(f"{source}: transition {row} ends episode {int(episode[row])} without next.done set")
    if not bool(done[-1]):
        raise DataError(f"{source}: the last transition ({done.shape[0] - 1}) ends episode {int(episode[-1])} without next.done set")
    if (done[:-1] & ~changes).any():
        row = int(torch.nonzero(done[:-1] & ~changes)[0])
        raise DataError(f"{source}: transition {row} is marked done but episode {int(episode[row])} continues after it")
    # a transition's next observation is the following transition's observation inside an episode
    inside = ~done[:-1]
    gap = (td["next", "observation"][:-1] - td["observation"][1:]).abs().amax(-1)
    if (inside & (gap > 1e-5)).any():
        row = int(torch.nonzero(inside & (gap > 1e-5))[0])
        raise DataError(f"{source}: transition {row}'s next observation is not transition {row + 1}'s observation inside episode {int(episode[row])}")
    return td


def fingerprint(td: TensorDictBase) -> str:
    """A short content hash of a demonstration set (observations, actions, next observations, episodes)."""
    digest = hashlib.sha256()
    for key in ("observation", "action", ("next", "observation"), "episode"):
        digest.update(td.get(key).contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


def num_episodes(td: TensorDictBase) -> int:
    """Number of distinct episodes in a demonstration set."""
    return int(td["episode"].unique().numel())


def episode_returns(td: TensorDictBase) -> torch.Tensor | None:
    """Each episode's summed reward, in order of appearance; None when the data hold no rewards (NaN: files
    without a ``rewards`` array)."""
    reward = td["next", "reward"].reshape(-1).double()
    if not torch.isfinite(reward).all():
        return None
    _, index = torch.unique_consecutive(td["episode"].reshape(-1), return_inverse=True)
    return torch.zeros(int(index.max()) + 1, dtype=torch.float64).index_add_(0, index, reward)


def select_episodes(td: TensorDictBase, count: int) -> TensorDictBase:
    """The first ``count`` episodes (in order of appearance)."""
    ids = td["episode"].unique_consecutive()
    if count > len(ids):
        raise DataError(f"demonstrations: asked for {count} episodes, the data hold {len(ids)}")
    return td[torch.isin(td["episode"], ids[:count])]


def split_episodes(td: TensorDictBase, validation_fraction: float, seed: int) -> tuple[TensorDictBase, TensorDictBase]:
    """Split by whole episodes into (train, validation).

    With a positive fraction, validation gets at least one episode and training keeps at least one; with a
    single episode or a zero fraction, both are the whole set (the error is then a training error).
    """
    ids = td["episode"].unique()
    if validation_fraction <= 0 or len(ids) < 2:
        return td, td
    generator = torch.Generator().manual_seed(seed)
    perm = ids[torch.randperm(len(ids), generator=generator)]
    n_val = min(max(1, int(round(validation_fraction * len(ids)))), len(ids) - 1)
    in_val = torch.isin(td["episode"], perm[:n_val])
    return td[~in_val], td[in_val]


def save_demonstrations(td: TensorDictBase, path: str | os.PathLike) -> Path:
    """Write a demonstration set to one ``.npz`` file (atomically: no partial file on failure)."""
    path = Path(path)
    arrays = {
        "observation": td["observation"].numpy(),
        "action": td["action"].numpy(),
        "episode": td["episode"].numpy(),
    }
    for key in NEXT_KEYS:
        arrays[f"next_{key}"] = td["next", key].numpy()
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)
    return path


def load_demonstrations(path: str | os.PathLike) -> TensorDict:
    """Read a file written by :func:`save_demonstrations` or a trajectory npz (``observations``,
    ``actions``, ``episode_lengths``; optionally ``rewards``, ``terminals``). No pickles are loaded."""
    path = Path(path)
    if not path.exists():
        raise DataError(f"data.path: file '{path}' does not exist")
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as err:
        raise DataError(f"data.path: '{path}' is not a readable npz file ({type(err).__name__})") from None
    if "observations" in arrays:
        missing = [k for k in ("actions", "episode_lengths") if k not in arrays]
        if missing:
            raise DataError(f"data.path: '{path}' lacks the array '{missing[0]}'")
        return from_trajectories(
            arrays["observations"],
            arrays["actions"],
            arrays["episode_lengths"],
            rewards=arrays.get("rewards"),
            terminals=arrays.get("terminals"),
            source=f"'{path.name}'",
        )
    needed = ["observation", "action", "episode"] + [f"next_{k}" for k in NEXT_KEYS]
    missing = [k for k in needed if k not in arrays]
    if missing:
        raise DataError(
            f"data.path: '{path}' has neither 'observations' (trajectory format) nor '{missing[0]}' (transition format)"
        )
    n = arrays["observation"].shape[0]
    try:
        td = TensorDict(
            {
                "observation": torch.as_tensor(arrays["observation"]),
                "action": torch.as_tensor(arrays["action"]),
                "episode": torch.as_tensor(arrays["episode"]),
                "next": {k: torch.as_tensor(arrays[f"next_{k}"]) for k in NEXT_KEYS},
            },
            batch_size=[n],
        )
    except RuntimeError as err:
        raise DataError(f"data.path: '{path}' arrays disagree in length ({err})") from None
    return td
