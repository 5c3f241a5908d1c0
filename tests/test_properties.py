"""Property-based checks (hypothesis): demonstration validation, storage, splitting and the statistics hold for
every generated input, not only the hand-picked ones."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict

from ccil_rl.data.demos import (
    fingerprint,
    load_demonstrations,
    save_demonstrations,
    split_episodes,
    validate_demonstrations,
)
from ccil_rl.errors import DataError
from ccil_rl.stats import bootstrap_ci, iqm, paired_permutation_test, summarize

SETTINGS = settings(max_examples=40, deadline=None)


@st.composite
def demonstrations(draw) -> TensorDict:
    """A valid TED demonstration set: 1–5 episodes of 2–12 steps, random dimensions and values."""
    lengths = draw(st.lists(st.integers(2, 12), min_size=1, max_size=5))
    obs_dim, act_dim = draw(st.integers(1, 6)), draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    rows = {"observation": [], "action": [], "next_observation": [], "done": [], "episode": []}
    for index, length in enumerate(lengths):
        states = rng.standard_normal((length + 1, obs_dim)).astype(np.float32)
        rows["observation"].append(states[:-1])
        rows["next_observation"].append(states[1:])
        rows["action"].append(rng.uniform(-1, 1, (length, act_dim)).astype(np.float32))
        done = np.zeros((length, 1), dtype=bool)
        done[-1] = True
        rows["done"].append(done)
        rows["episode"].append(np.full(length, index))
    cat = {k: torch.from_numpy(np.concatenate(v)) for k, v in rows.items()}
    n = cat["observation"].shape[0]
    return TensorDict({
        "observation": cat["observation"], "action": cat["action"], "episode": cat["episode"],
        "next": {"observation": cat["next_observation"], "reward": torch.zeros(n, 1), "done": cat["done"],
                 "terminated": cat["done"].clone(), "truncated": torch.zeros(n, 1, dtype=torch.bool)},
    }, batch_size=[n])


@SETTINGS
@given(demonstrations())
def test_valid_demonstrations_pass_and_survive_a_round_trip(tmp_path_factory, demos):
    validate_demonstrations(demos, action_low=-1.0, action_high=1.0)
    path = save_demonstrations(demos, tmp_path_factory.mktemp("npz") / "demos.npz")
    loaded = load_demonstrations(path)
    assert fingerprint(loaded) == fingerprint(demos)
    validate_demonstrations(loaded)


@SETTINGS
@given(demonstrations(), st.data(), st.sampled_from(["observation", "action", "next.observation"]),
       st.sampled_from([float("nan"), float("inf"), float("-inf")]))
def test_a_non_finite_value_anywhere_names_its_field_and_row(demos, data, field, bad):
    key = tuple(field.split(".")) if "." in field else field
    value = demos.get(key)
    row = data.draw(st.integers(0, value.shape[0] - 1))
    col = data.draw(st.integers(0, value.shape[1] - 1))
    value[row, col] = bad
    with pytest.raises(DataError, match=rf"^demonstrations\.{field}: non-finite value at transition {row}$"):
        validate_demonstrations(demos)


@SETTINGS
@given(demonstrations(), st.data())
def test_an_action_outside_the_box_names_its_row(demos, data):
    row = data.draw(st.integers(0, demos.shape[0] - 1))
    demos["action"][row, 0] = data.draw(st.sampled_from([-1.5, 1.5]))
    with pytest.raises(DataError, match=rf"^demonstrations\.action: transition {row} is (below|above)"):
        validate_demonstrations(demos, action_low=-1.0, action_high=1.0)


@SETTINGS
@given(demonstrations(), st.data())
def test_a_broken_episode_boundary_is_reported(demos, data):
    ends = torch.nonzero(demos["next", "done"].reshape(-1)).reshape(-1).tolist()
    end = data.draw(st.sampled_from(ends))
    demos["next", "done"][end] = False
    # one episode left without its only boundary is reported as a file without episode boundaries
    with pytest.raises(DataError, match=rf"transition \(?{end}\)? .*without next\.done set|: no episode boundaries \("):
        validate_demonstrations(demos)


@SETTINGS
@given(demonstrations(), st.floats(0.0, 0.9), st.integers(0, 1000))
def test_the_validation_split_keeps_whole_episodes_and_some_training_data(demos, fraction, seed):
    train, validation = split_episodes(demos, fraction, seed)
    episodes = demos["episode"].unique()
    assert train.shape[0] > 0 and validation.shape[0] > 0
    if fraction > 0 and len(episodes) > 1:
        assert set(train["episode"].tolist()).isdisjoint(validation["episode"].tolist())
        assert train.shape[0] + validation.shape[0] == demos.shape[0]
    for part in (train, validation):
        for e in part["episode"].unique():
            assert (part["episode"] == e).sum() == (demos["episode"] == e).sum()  # never a partial episode


finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@SETTINGS
@given(st.lists(st.tuples(finite, finite), min_size=1, max_size=10))
def test_the_permutation_test_is_a_symmetric_probability(pairs):
    a, b = [p[0] for p in pairs], [p[1] for p in pairs]
    p = paired_permutation_test(a, b)
    assert 0.0 < p <= 1.0
    assert p == paired_permutation_test(b, a)
    assert paired_permutation_test(a, a) == 1.0


@SETTINGS
@given(st.lists(finite, min_size=2, max_size=30))
def test_summaries_are_ordered_and_contain_the_mean(values):
    lo, hi = bootstrap_ci(values)
    s = summarize(values)
    tol = 1e-9 * (1 + max(abs(v) for v in values))
    assert min(values) - tol <= lo <= s["mean"] + tol and s["mean"] - tol <= hi <= max(values) + tol
    assert min(values) - tol <= iqm(values) <= max(values) + tol
    assert s["std"] >= 0
