"""Aggregation over seeds: IQM, bootstrap CI, paired permutation test, summarize."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import stats as sps

from ccil_rl.stats import bootstrap_ci, iqm, paired_permutation_test, summarize


# -------------------------------------------------------------------------------------------- IQM
@pytest.mark.parametrize(
    "values,expected",
    [
        ([1, 2, 3, 4], 2.5),  # mean of the middle two
        ([4, 1, 3, 2], 2.5),  # order does not matter
        ([1, 2, 3, 4, 100, -100, 5, 6], 3.5),  # n = 8: the middle four, outliers ignored
        ([1, 2, 3, 4, 5], 3.0),  # n = 5: weights 0.75, 1, 0.75 on 2, 3, 4
        ([1, 2, 4, 8, 16], (0.75 * 2 + 4 + 0.75 * 8) / 2.5),
        ([7.0], 7.0),
        ([2.0, 4.0], 3.0),
        ([5, 5, 5, 5, 5, 5], 5.0),
    ],
)
def test_iqm_hand_values(values, expected):
    assert iqm(values) == pytest.approx(expected)


def test_iqm_matches_trimmed_mean_when_n_divisible_by_4():
    rng = np.random.default_rng(0)
    for n in (4, 8, 12, 40):
        x = rng.normal(size=n)
        assert iqm(x) == pytest.approx(sps.trim_mean(x, 0.25))


def test_iqm_empty_raises():
    with pytest.raises(ValueError):
        iqm([])


# -------------------------------------------------------------------------------------- bootstrap
def test_bootstrap_ci():
    x = np.random.default_rng(0).normal(10.0, 2.0, size=30)
    lo, hi = bootstrap_ci(x)
    assert lo < x.mean() < hi
    # about the normal-theory interval mean ± 1.96·s/√n
    half = 1.96 * x.std(ddof=1) / np.sqrt(len(x))
    assert hi - lo == pytest.approx(2 * half, rel=0.2)
    assert bootstrap_ci(x, seed=3) == bootstrap_ci(x, seed=3)
    lo90, hi90 = bootstrap_ci(x, confidence=0.9)
    assert lo <= lo90 and hi90 <= hi
    assert bootstrap_ci([3.0, 3.0, 3.0]) == (3.0, 3.0)


# -------------------------------------------------------------------------------- permutation test
@pytest.mark.parametrize(
    "a,b,expected",
    [
        ([1, 2, 3, 4, 5], [0, 0, 0, 0, 0], 2 / 32),  # all five differences positive: only ±all reach the mean
        ([0, 0, 0, 0, 0], [1, 2, 3, 4, 5], 2 / 32),  # two-sided
        ([1, 1, 1], [0, 0, 0], 2 / 8),
        ([1, -1], [0, 0], 1.0),
        ([3, 3], [3, 3], 1.0),  # no difference at all
        ([1], [0], 1.0),
    ],
)
def test_paired_permutation_test_exact_small_cases(a, b, expected):
    assert paired_permutation_test(a, b) == pytest.approx(expected)


def test_paired_permutation_test_by_enumeration():
    d = np.array([2.0, -1.0, 3.0, 0.5])
    observed = abs(d.mean())
    count = sum(abs((np.array(s) * d).mean()) >= observed - 1e-12 for s in itertools.product((1, -1), repeat=4))
    # |±2 ±1 ±3 ±0.5| ≥ 4.5 for the sums 6.5, 5.5, 4.5 and their negatives
    assert count == 6
    assert paired_permutation_test(d, np.zeros(4)) == pytest.approx(count / 16)


def test_paired_permutation_test_monte_carlo_for_many_seeds():
    a = np.arange(20, dtype=float) + 1.0  # all differences positive: the exact p is 2 / 2^20
    assert paired_permutation_test(a, np.zeros(20), resamples=20_000) < 1e-3
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=20), rng.normal(size=20)
    assert paired_permutation_test(x, x) == 1.0
    p = paired_permutation_test(x, y, resamples=20_000, seed=1)
    assert p == paired_permutation_test(x, y, resamples=20_000, seed=1)  # seeded
    assert 0.0 < p <= 1.0
    # agrees with an exact enumeration on the first 12 pairs to Monte Carlo accuracy
    d = x[:12] - y[:12]
    exact = np.mean([abs((np.array(s) * d).mean()) >= abs(d.mean()) - 1e-12 for s in itertools.product((1, -1), repeat=12)])
    assert paired_permutation_test(x[:12], y[:12]) == pytest.approx(exact)
    with pytest.raises(ValueError):
        paired_permutation_test([], [])


# -------------------------------------------------------------------------------------- summarize
def test_summarize():
    x = [1.0, 2.0, 3.0, 4.0]
    s = summarize(x)
    assert set(s) == {"mean", "std", "iqm", "ci95"}
    assert s["mean"] == pytest.approx(2.5)
    assert s["std"] == pytest.approx(np.std(x, ddof=1))
    assert s["iqm"] == pytest.approx(2.5)
    lo, hi = s["ci95"]
    assert 1.0 <= lo <= 2.5 <= hi <= 4.0
    one = summarize([5.0])
    assert one == {"mean": 5.0, "std": 0.0, "iqm": 5.0, "ci95": [5.0, 5.0]}
