"""museum_mj.lab.stats against hand computations and seeded simulations.

Each interval is checked twice: once against the textbook formula written out here (t
quantile, Wilson score, Newcombe's hybrid score, binomial sums), once by its coverage of a
known truth on seeded simulated data. Runs in a few seconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from museum_mj.lab import stats

Z = 1.959963984540054  # the standard normal's 97.5 % quantile


# Means: Student t.


def test_mean_interval_by_hand():
    values = [3.0, 7.0, 1.0, 9.0, 5.0, 11.0]
    n = len(values)
    mean = sum(values) / n  # 6.0
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = sps.t.ppf(0.975, n - 1) * sd / math.sqrt(n)
    got = stats.mean_interval(values)
    assert got.n == n
    assert got.estimate == pytest.approx(6.0)
    assert got.low == pytest.approx(mean - half, rel=1e-12)
    assert got.high == pytest.approx(mean + half, rel=1e-12)
    assert got.half_width == pytest.approx(half, rel=1e-12)
    # t(5) quantile 2.5706: the interval is wider than a normal one would be
    assert half == pytest.approx(2.570582 * sd / math.sqrt(n), rel=1e-6)
    assert got.text(1) == f"6.0 [{mean - half:.1f}, {mean + half:.1f}]"


def test_mean_interval_of_too_few_values_has_nan_bounds():
    empty = stats.mean_interval([])
    assert empty.n == 0 and math.isnan(empty.estimate)
    one = stats.mean_interval([4.5])
    assert one.n == 1 and one.estimate == 4.5
    assert math.isnan(one.low) and math.isnan(one.high)
    assert not one.above(0) and not one.below(10)  # a NaN interval decides nothing


def test_mean_interval_covers_the_true_mean_95_percent_of_the_time():
    rng = np.random.default_rng(20240601)
    repetitions, n, mu = 2000, 8, 3.0
    hits = 0
    for _ in range(repetitions):
        ci = stats.mean_interval(rng.normal(mu, 2.0, n))
        hits += ci.low <= mu <= ci.high
    assert 0.93 <= hits / repetitions <= 0.97, hits / repetitions


# Seed-paired differences.


def test_paired_difference_uses_only_common_seeds():
    a = {0: 10.0, 1: 12.0, 2: 15.0, 3: 11.0, 7: 1000.0}
    b = {0: 8.0, 1: 11.0, 2: 12.0, 3: 10.0, 9: -1000.0}
    d = stats.paired_difference(a, b)
    diffs = [2.0, 1.0, 3.0, 1.0]  # seeds 0-3; seeds 7 and 9 have no partner
    assert d.n == 4
    assert d.estimate == pytest.approx(np.mean(diffs))
    ref = stats.mean_interval(diffs)
    assert (d.low, d.high) == pytest.approx((ref.low, ref.high))
    half = sps.t.ppf(0.975, 3) * np.std(diffs, ddof=1) / 2
    assert (d.low, d.high) == pytest.approx((1.75 - half, 1.75 + half))


def test_pairing_removes_shared_variation():
    """Huge per-seed offsets shared by both modes: the paired interval stays narrow."""
    rng = np.random.default_rng(7)
    offset = rng.normal(0, 100.0, 30)
    a = {s: 500 + offset[s] + 5 + rng.normal(0, 1) for s in range(30)}
    b = {s: 500 + offset[s] for s in range(30)}
    d = stats.paired_difference(a, b)
    assert d.above(0) and d.half_width < 1.0
    unpaired = (
        stats.mean_interval(list(a.values())).low - stats.mean_interval(list(b.values())).high
    )
    assert unpaired < 0  # the two means' own intervals overlap: pairing is what decides


def test_paired_difference_without_common_seeds_is_empty():
    d = stats.paired_difference({0: 1.0}, {1: 2.0})
    assert d.n == 0 and math.isnan(d.estimate)


# Rates: Wilson score interval, exact binomial test, Newcombe difference.


def wilson_by_hand(k: int, n: int) -> tuple[float, float]:
    p = k / n
    centre = (k + Z * Z / 2) / (n + Z * Z)
    half = Z * math.sqrt(n) / (n + Z * Z) * math.sqrt(p * (1 - p) + Z * Z / (4 * n))
    return centre - half, centre + half


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        (0, 10, 0.0, 0.2775),  # z^2 / (n + z^2)
        (5, 10, 0.2366, 0.7634),
        (10, 10, 0.7225, 1.0),
        (1, 10, 0.0179, 0.4042),
        (24, 100, 0.1669, 0.3323),
    ],
)
def test_wilson_known_values(k, n, low, high):
    got = stats.wilson(k, n)
    assert got.estimate == pytest.approx(k / n)
    assert got.n == n
    assert (got.low, got.high) == pytest.approx((low, high), abs=5e-5)
    hand = wilson_by_hand(k, n)
    assert got.low == pytest.approx(max(0.0, hand[0]), abs=1e-12)
    assert got.high == pytest.approx(min(1.0, hand[1]), abs=1e-12)


def test_wilson_of_nothing_is_nan():
    got = stats.wilson(0, 0)
    assert got.n == 0 and math.isnan(got.estimate) and math.isnan(got.low)


@given(n=st.integers(1, 2000), data=st.data())
@settings(max_examples=300, deadline=None)
def test_wilson_bounds_are_ordered_and_contain_the_rate(n, data):
    k = data.draw(st.integers(0, n))
    got = stats.wilson(k, n)
    assert 0.0 <= got.low <= got.estimate <= got.high <= 1.0, (k, n, got)


def binomial_pmf(i: int, n: int, p: float) -> float:
    return math.comb(n, i) * p**i * (1 - p) ** (n - i)


@pytest.mark.parametrize(("k", "n"), [(0, 10), (2, 40), (9, 40), (13, 40), (30, 40), (24, 100)])
def test_binomial_p_is_a_sum_of_binomial_probabilities(k, n):
    chance = 1 / 3
    less = sum(binomial_pmf(i, n, chance) for i in range(k + 1))
    greater = sum(binomial_pmf(i, n, chance) for i in range(k, n + 1))
    observed = binomial_pmf(k, n, chance)
    two = sum(
        binomial_pmf(i, n, chance)
        for i in range(n + 1)
        if binomial_pmf(i, n, chance) <= observed * (1 + 1e-7)
    )
    assert stats.binomial_p(k, n, chance) == pytest.approx(less, rel=1e-9)
    assert stats.binomial_p(k, n, chance, "less") == pytest.approx(less, rel=1e-9)
    assert stats.binomial_p(k, n, chance, "greater") == pytest.approx(greater, rel=1e-9)
    assert stats.binomial_p(k, n, chance, "two-sided") == pytest.approx(min(1.0, two), rel=1e-9)


def test_binomial_p_of_nothing_is_nan():
    assert math.isnan(stats.binomial_p(0, 0, 0.5))


def test_rate_difference_against_newcombe_1998():
    """Newcombe (1998), Stat Med 17:873, Table II example (a): 56/70 - 48/80, method 10."""
    got = stats.rate_difference(56, 70, 48, 80)
    assert got.estimate == pytest.approx(0.2)
    assert (got.low, got.high) == pytest.approx((0.0524, 0.3339), abs=1e-4)
    assert got.n == 70


def test_rate_difference_sign_and_symmetry():
    up = stats.rate_difference(30, 40, 10, 40)
    down = stats.rate_difference(10, 40, 30, 40)
    assert up.estimate == pytest.approx(0.5) and up.above(0)
    assert down.estimate == pytest.approx(-0.5) and down.below(0)
    assert (down.low, down.high) == pytest.approx((-up.high, -up.low))
    tie = stats.rate_difference(10, 40, 10, 40)
    assert tie.estimate == 0 and tie.low < 0 < tie.high
    assert math.isnan(stats.rate_difference(1, 0, 1, 10).estimate)


def test_rate_difference_contains_the_true_difference_most_of_the_time():
    rng = np.random.default_rng(11)
    p1, p2, n1, n2 = 0.24, 0.15, 60, 80
    repetitions = 1000
    hits = 0
    for _ in range(repetitions):
        d = stats.rate_difference(int(rng.binomial(n1, p1)), n1, int(rng.binomial(n2, p2)), n2)
        hits += d.low <= p1 - p2 <= d.high
    assert 0.93 <= hits / repetitions <= 0.975, hits / repetitions


@given(
    values=st.lists(
        st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False), min_size=2, max_size=50
    )
)
@settings(max_examples=200, deadline=None)
def test_mean_interval_contains_its_estimate(values):
    got = stats.mean_interval(values)
    assert got.low <= got.estimate <= got.high
    assert got.n == len(values)
