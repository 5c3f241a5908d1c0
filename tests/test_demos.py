"""Demonstrations: TED layout of collected data, validation, save/load, the trajectory npz format."""
from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from ccil_rl.data.demos import (
    collect_demonstrations,
    collect_in_chunks,
    from_trajectories,
    load_demonstrations,
    num_episodes,
    save_demonstrations,
    select_episodes,
    split_episodes,
    validate_demonstrations,
)
from ccil_rl.errors import DataError
from ccil_rl.tasks import get_task

from conftest import D4RL_HOPPER

TASK = get_task("pendulum_cont")
BOUNDS = dict(obs_dim=3, action_dim=1, action_low=TASK.action_low, action_high=TASK.action_high)


# ------------------------------------------------------------------------------------------ collection
def test_collected_demonstrations_are_ted(cont_demos):
    d = cont_demos
    n = 3 * 60
    assert d.batch_size == torch.Size([n])
    expected = {
        "observation": ((n, 3), torch.float32),
        "action": ((n, 1), torch.float32),
        "episode": ((n,), torch.int64),
        ("next", "observation"): ((n, 3), torch.float32),
        ("next", "reward"): ((n, 1), torch.float32),
        ("next", "done"): ((n, 1), torch.bool),
        ("next", "terminated"): ((n, 1), torch.bool),
        ("next", "truncated"): ((n, 1), torch.bool),
    }
    for key, (shape, dtype) in expected.items():
        assert key in d.keys(True), key
        assert d[key].shape == shape and d[key].dtype == dtype, key
    # episode ids: 0, 1, 2 in contiguous blocks of 60
    assert torch.equal(d["episode"], torch.arange(3).repeat_interleave(60))
    assert num_episodes(d) == 3
    done = d["next", "done"].squeeze(-1)
    for ep in range(3):
        rows = torch.nonzero(d["episode"] == ep).flatten()
        assert int(done[rows].sum()) == 1 and bool(done[rows[-1]])
    # done = terminated | truncated; these episodes are cut by the rollout length, so truncated
    torch.testing.assert_close(d["next", "done"], d["next", "terminated"] | d["next", "truncated"])
    assert not d["next", "terminated"].any()
    # no transition crosses an episode boundary: next observation is the following observation inside episodes
    inside = ~done[:-1]
    torch.testing.assert_close(d["next", "observation"][:-1][inside], d["observation"][1:][inside])
    # and it is the true dynamics of the recorded action; the action is the expert's
    torch.testing.assert_close(d["next", "observation"], TASK.true_dynamics(d["observation"], d["action"]))
    torch.testing.assert_close(d["action"], TASK.make_expert().module(d["observation"]))
    validate_demonstrations(d, **BOUNDS)


def test_collection_stops_each_episode_at_its_first_done():
    """Rolling longer than the 500-step horizon keeps exactly the first episode of every env row."""
    env = TASK.make_env(2, 0)
    d = collect_demonstrations(env, TASK.make_expert(), 2, 510)
    assert d.shape[0] == 1000
    assert torch.equal(d["episode"], torch.arange(2).repeat_interleave(500))
    assert int(d["next", "done"].sum()) == 2
    assert d["next", "truncated"].squeeze(-1)[[499, 999]].all()
    validate_demonstrations(d, **BOUNDS)


def test_collection_more_episodes_than_envs_and_only_successful():
    env = TASK.make_env(2, 0)
    d = collect_demonstrations(env, TASK.make_expert(), 5, 20)
    assert num_episodes(d) == 5 and d.shape[0] == 100
    validate_demonstrations(d, **BOUNDS)
    # nothing is upright after 20 steps from the bottom: only_successful cannot find enough episodes
    with pytest.raises(DataError, match="successful"):
        collect_demonstrations(env, TASK.make_expert(), 2, 20, success_fn=TASK.success_fn, only_successful=True, max_attempts=2)
    with pytest.raises(ValueError):
        collect_demonstrations(env, TASK.make_expert(), 2, 20, only_successful=True)


def test_one_chunk_is_exactly_the_one_shot_collection():
    one_shot = collect_demonstrations(TASK.make_env(3, 5), TASK.make_expert(), 3, 40)
    chunked = collect_in_chunks(TASK.make_env, TASK.make_expert(), 3, 40, seed=5, chunk_episodes=3)
    assert (chunked == one_shot).all()


def test_chunks_of_a_gymnasium_env_give_every_row_the_seed_it_has_in_one_env():
    """MuJoCo rows are seeded seed + i: five episodes in chunks of two start where the five of one env do (and
    then agree up to the rounding of the expert's matrix product at another batch size), ids running on."""
    hopper = get_task("hopper")
    one_shot = collect_demonstrations(hopper.make_env(5, 11), hopper.make_expert(), 5, 30)
    chunked = collect_in_chunks(hopper.make_env, hopper.make_expert(), 5, 30, seed=11, chunk_episodes=2)
    assert chunked.shape == one_shot.shape
    assert torch.equal(chunked["observation"][::30], one_shot["observation"][::30])
    torch.testing.assert_close(chunked["next", "observation"], one_shot["next", "observation"], atol=1e-3, rtol=0)
    assert torch.equal(chunked["episode"], torch.arange(5).repeat_interleave(30))


def test_chunks_of_a_torch_simulator_are_seeded_apart_and_keep_the_layout():
    chunked = collect_in_chunks(TASK.make_env, TASK.make_expert(), 5, 20, seed=0, chunk_episodes=2)
    assert torch.equal(chunked["episode"], torch.arange(5).repeat_interleave(20))
    starts = chunked["observation"][::20]
    assert torch.equal(starts[:2], TASK.make_env(2, 0).reset()["observation"])
    assert torch.equal(starts[2:4], TASK.make_env(2, 2).reset()["observation"])  # chunk 1: seed + 2
    assert len({tuple(s.tolist()) for s in starts}) == 5
    validate_demonstrations(chunked, **BOUNDS)
    with pytest.raises(ValueError, match="chunk_episodes"):
        collect_in_chunks(TASK.make_env, TASK.make_expert(), 5, 20, seed=0, chunk_episodes=0)


# ------------------------------------------------------------------------------------------ validation
def _nan(d):
    d["observation"][5, 1] = float("nan")
    return d


def _nan_next(d):
    d["next", "observation"][7, 0] = float("inf")
    return d


def _obs_dim(d):
    d.set("observation", torch.cat((d["observation"], torch.zeros(d.shape[0], 1)), -1))
    d.set(("next", "observation"), torch.cat((d["next", "observation"], torch.zeros(d.shape[0], 1)), -1))
    return d


def _act_dim(d):
    d.set("action", torch.cat((d["action"], d["action"]), -1))
    return d


def _above(d):
    d["action"][4] = 3.5
    return d


def _below(d):
    d["action"][9] = -4.0
    return d


def _done_missing(d):
    d["next", "done"][59] = False  # the last transition of episode 0
    return d


def _done_inside(d):
    d["next", "done"][10] = True
    return d


def _next_mismatch(d):
    d["next", "observation"][20] += 0.1
    return d


def _integer_obs(d):
    d.set("observation", d["observation"].round().to(torch.int64))
    return d


@pytest.mark.parametrize(
    "corrupt,match",
    [
        (_nan, r"observation: non-finite value at transition 5"),
        (_nan_next, r"next\.observation: non-finite value at transition 7"),
        (_obs_dim, r"observation: expected dimension 3"),
        (_act_dim, r"action: expected dimension 1"),
        (_above, r"action: transition 4 is above"),
        (_below, r"action: transition 9 is below"),
        (lambda d: d.exclude("action"), r"missing key 'action'"),
        (lambda d: d.exclude("observation"), r"missing key 'observation'"),
        (lambda d: d.exclude(("next", "observation")), r"missing key 'next\.observation'"),
        (lambda d: d.exclude(("next", "done")), r"missing key 'next\.done'"),
        (lambda d: d.exclude("episode"), r"missing key 'episode'"),
        (lambda d: d[:0], r"non-empty"),
        (_done_missing, r"transition 59 ends episode 0 without next\.done"),
        (_done_inside, r"transition 10 is marked done"),
        (_next_mismatch, r"transition 20's next observation is not transition 21's observation"),
        (_integer_obs, r"observation: expected floating point"),
    ],
    ids=[
        "nan", "inf_next", "obs_dim", "action_dim", "above_bound", "below_bound", "missing_action",
        "missing_observation", "missing_next_observation", "missing_done", "missing_episode", "empty",
        "boundary_without_done", "done_inside_episode", "next_obs_mismatch", "integer_obs",
    ],
)
def test_validate_rejects(demos, corrupt, match):
    bad = corrupt(demos)
    with pytest.raises(DataError, match=match) as info:
        validate_demonstrations(bad, **BOUNDS, source="mydemos")
    assert str(info.value).startswith("mydemos")
    assert "\n" not in str(info.value)


def test_validate_accepts_good_data_and_optional_checks(demos):
    assert validate_demonstrations(demos, **BOUNDS) is demos
    # dimension and bound checks are optional
    validate_demonstrations(_act_dim(demos.clone()))
    validate_demonstrations(_above(demos.clone()))
    # a transition on the bound (and within the 1e-5 tolerance) is fine
    d = demos.clone()
    d["action"][0] = 3.0 + 1e-6
    validate_demonstrations(d, **BOUNDS)


# --------------------------------------------------------------------------------------- save / load
def test_save_load_round_trip(tmp_path, cont_demos):
    path = save_demonstrations(cont_demos, tmp_path / "sub" / "demos.npz")
    assert path.exists()
    assert sorted(os.listdir(path.parent)) == ["demos.npz"]  # no temporary file left behind
    loaded = load_demonstrations(path)
    assert set(loaded.keys(True, True)) == set(cont_demos.keys(True, True))
    for key in cont_demos.keys(True, True):
        assert loaded[key].dtype == cont_demos[key].dtype, key
        assert loaded[key].shape == cont_demos[key].shape, key
        assert torch.equal(loaded[key], cont_demos[key]), key
    validate_demonstrations(loaded, **BOUNDS)


def test_save_load_round_trip_keeps_nan_rewards(tmp_path):
    td = from_trajectories(np.arange(12, dtype=np.float32).reshape(6, 2), np.zeros((6, 1), np.float32), [3, 3])
    loaded = load_demonstrations(save_demonstrations(td, tmp_path / "t.npz"))
    for key in td.keys(True, True):
        assert torch.equal(loaded[key], td[key]) or torch.allclose(loaded[key], td[key], equal_nan=True), key


def _write_trajectories(path, **arrays):
    np.savez(path, **arrays)
    return path


def test_trajectory_npz_gives_per_trajectory_transitions(tmp_path):
    obs = np.arange(14, dtype=np.float32).reshape(7, 2)  # trajectories of 3 and 4 steps
    act = 100 + np.arange(7, dtype=np.float32).reshape(7, 1)
    path = _write_trajectories(tmp_path / "traj.npz", observations=obs, actions=act, episode_lengths=np.array([3, 4]))
    td = load_demonstrations(path)
    assert td.shape[0] == 5  # (3 − 1) + (4 − 1)
    rows, nxt = [0, 1, 3, 4, 5], [1, 2, 4, 5, 6]
    assert torch.equal(td["observation"], torch.from_numpy(obs[rows]))
    assert torch.equal(td["action"], torch.from_numpy(act[rows]))
    assert torch.equal(td["next", "observation"], torch.from_numpy(obs[nxt]))
    assert torch.equal(td["episode"], torch.tensor([0, 0, 1, 1, 1]))
    assert td["next", "done"].squeeze(-1).tolist() == [False, True, False, False, True]
    assert torch.equal(td["next", "truncated"], td["next", "done"])
    assert not td["next", "terminated"].any()
    assert torch.isnan(td["next", "reward"]).all()  # no rewards in the file
    validate_demonstrations(td, obs_dim=2, action_dim=1)


def test_trajectory_npz_with_rewards_and_terminals(tmp_path):
    obs = np.arange(14, dtype=np.float32).reshape(7, 2)
    rewards = np.arange(7, dtype=np.float32) * 10
    terminals = np.array([0, 0, 0, 0, 0, 0, 1], dtype=bool)  # the second trajectory terminates
    path = _write_trajectories(
        tmp_path / "traj.npz", observations=obs, actions=np.zeros((7, 1), np.float32),
        episode_lengths=np.array([3, 4]), rewards=rewards, terminals=terminals,
    )
    td = load_demonstrations(path)
    assert td["next", "reward"].squeeze(-1).tolist() == [0.0, 10.0, 30.0, 40.0, 50.0]
    assert td["next", "terminated"].squeeze(-1).tolist() == [False, False, False, False, True]
    assert td["next", "truncated"].squeeze(-1).tolist() == [False, True, False, False, False]
    assert td["next", "done"].squeeze(-1).tolist() == [False, True, False, False, True]


@pytest.mark.skipif(not D4RL_HOPPER.exists(), reason="the released D4RL hopper file is not available")
def test_real_d4rl_hopper_file():
    raw = np.load(D4RL_HOPPER)
    lengths = raw["episode_lengths"]
    assert raw["observations"].shape[0] == 24155 and len(lengths) == 25
    td = load_demonstrations(D4RL_HOPPER)
    assert td.shape[0] == 24130
    assert num_episodes(td) == 25
    assert td["observation"].shape[-1] == 11 and td["action"].shape[-1] == 3
    counts = torch.bincount(td["episode"])
    assert torch.equal(counts, torch.as_tensor(lengths) - 1)
    # spot-check trajectories against the raw arrays: (obs[:-1], act[:-1], obs[1:])
    starts = np.concatenate(([0], np.cumsum(lengths)[:-1]))
    for traj in (0, 15, 24):
        s, n = starts[traj], lengths[traj]
        part = td[td["episode"] == traj]
        assert torch.equal(part["observation"], torch.from_numpy(raw["observations"][s : s + n - 1]))
        assert torch.equal(part["action"], torch.from_numpy(raw["actions"][s : s + n - 1]))
        assert torch.equal(part["next", "observation"], torch.from_numpy(raw["observations"][s + 1 : s + n]))
        assert bool(part["next", "done"][-1]) and not part["next", "done"][:-1].any()
    validate_demonstrations(td, obs_dim=11, action_dim=3, source="hopper")


def _valid_traj(**over):
    arrays = dict(
        observations=np.random.default_rng(0).normal(size=(7, 3)).astype(np.float32),
        actions=np.zeros((7, 1), np.float32),
        episode_lengths=np.array([3, 4]),
    )
    arrays.update(over)
    return arrays


@pytest.mark.parametrize(
    "arrays,match",
    [
        (_valid_traj(episode_lengths=np.array([3, 5])), r"episode_lengths: they sum to 8 but there are 7"),
        (_valid_traj(episode_lengths=np.array([1, 6])), r"trajectory 0 has 1 step"),
        (_valid_traj(episode_lengths=np.array([6, 1])), r"trajectory 1 has 1 step"),
        (_valid_traj(actions=np.zeros((6, 1), np.float32)), r"observations have 7 rows but actions have 6"),
        (_valid_traj(observations=np.array(["a"] * 21).reshape(7, 3)), r"observations: expected a numeric array"),
        (_valid_traj(actions=np.array(["x"] * 7).reshape(7, 1)), r"actions: expected a numeric array"),
        (_valid_traj(episode_lengths=np.array([3.0, 4.0])), r"episode_lengths: expected integers"),
        (_valid_traj(observations=np.zeros(7, np.float32)), r"expected observations \[N, obs_dim\]"),
        (_valid_traj(observations=np.zeros((0, 3), np.float32), actions=np.zeros((0, 1), np.float32), episode_lengths=np.array([], dtype=np.int64)), r"no trajectories"),
    ],
    ids=["lengths_sum", "one_step_first", "one_step_last", "rows_mismatch", "string_obs", "string_actions", "float_lengths", "flat_obs", "empty"],
)
def test_trajectory_npz_errors(tmp_path, arrays, match):
    path = _write_trajectories(tmp_path / "bad.npz", **arrays)
    with pytest.raises(DataError, match=match):
        load_demonstrations(path)


def test_trajectory_npz_missing_array(tmp_path):
    arrays = _valid_traj()
    del arrays["episode_lengths"]
    path = _write_trajectories(tmp_path / "bad.npz", **arrays)
    with pytest.raises(DataError, match="episode_lengths"):
        load_demonstrations(path)
    path = _write_trajectories(tmp_path / "other.npz", foo=np.zeros(3))
    with pytest.raises(DataError, match="neither 'observations'"):
        load_demonstrations(path)


def test_load_missing_file(tmp_path):
    with pytest.raises(DataError, match=r"data\.path: file .*nope\.npz' does not exist"):
        load_demonstrations(tmp_path / "nope.npz")


def test_load_corrupted_files(tmp_path, cont_demos):
    good = save_demonstrations(cont_demos, tmp_path / "good.npz")
    data = good.read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not an npz file at all" * 10)
    flipped = tmp_path / "flipped.npz"
    mid = len(data) // 3
    flipped.write_bytes(data[:mid] + bytes(b ^ 0xFF for b in data[mid : mid + 64]) + data[mid + 64 :])
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    for path in (truncated, garbage, flipped, empty, tmp_path):
        with pytest.raises(DataError, match=r"data\.path"):
            load_demonstrations(path)


def test_load_pickled_object_arrays_are_refused(tmp_path):
    path = tmp_path / "obj.npz"
    np.savez(path, observations=np.array([{"a": 1}] * 3, dtype=object), actions=np.zeros((3, 1)), episode_lengths=np.array([3]))
    with pytest.raises(DataError):
        load_demonstrations(path)


# ------------------------------------------------------------------------------------ episode subsets
def _five_episodes():
    lengths = [3, 5, 2, 4, 6]
    obs = np.random.default_rng(1).normal(size=(sum(lengths), 2)).astype(np.float32)
    return from_trajectories(obs, np.zeros((len(obs), 1), np.float32), lengths), [l - 1 for l in lengths]


def test_split_episodes_keeps_whole_episodes():
    td, sizes = _five_episodes()
    train, val = split_episodes(td, 0.4, seed=0)
    assert num_episodes(val) == 2 and num_episodes(train) == 3
    train_ids, val_ids = set(train["episode"].tolist()), set(val["episode"].tolist())
    assert not train_ids & val_ids and train_ids | val_ids == set(range(5))
    for part in (train, val):
        for ep in part["episode"].unique().tolist():
            assert int((part["episode"] == ep).sum()) == sizes[ep]  # the whole episode
        validate_demonstrations(part)
    assert train.shape[0] + val.shape[0] == td.shape[0]
    # reproducible by seed; at least one validation episode even for tiny fractions
    again = split_episodes(td, 0.4, seed=0)[1]
    assert torch.equal(again["episode"], val["episode"])
    assert num_episodes(split_episodes(td, 0.01, seed=0)[1]) == 1
    seen = {tuple(sorted(set(split_episodes(td, 0.4, seed=s)[1]["episode"].tolist()))) for s in range(10)}
    assert len(seen) > 1


def test_split_single_episode():
    td = from_trajectories(np.zeros((4, 2), np.float32), np.zeros((4, 1), np.float32), [4])
    train, val = split_episodes(td, 0.5, seed=0)
    assert train.shape[0] == 3 and val.shape[0] == 3


def test_select_episodes_keeps_whole_episodes():
    td, sizes = _five_episodes()
    first = select_episodes(td, 2)
    assert first["episode"].unique().tolist() == [0, 1]
    assert first.shape[0] == sizes[0] + sizes[1]
    validate_demonstrations(first)
    assert select_episodes(td, 5).shape[0] == td.shape[0]
    with pytest.raises(DataError, match="asked for 6 episodes"):
        select_episodes(td, 6)


def test_validate_rejects_a_final_episode_without_done(demos):
    demos["next", "done"][-1] = False
    with pytest.raises(DataError, match="done"):
        validate_demonstrations(demos, **BOUNDS)
