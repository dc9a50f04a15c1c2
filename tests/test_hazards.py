"""museum_mj.lab.hazards on synthetic encounters with known separation rates: the censored
exponential MLE and its intervals (coverage over seeded replications), the bias that ignoring
censoring would bring, Kaplan-Meier on handmade data, the mixed/equal ratio, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from museum_mj.lab.hazards import (
    cell_hazards,
    exponential_rate,
    group_encounters,
    hazard_rows,
    kaplan_meier,
    km_median,
    mixed_equal_ratio,
)

WEIGHTS = (0.5, 1.0, 1.5)


def encounters(rng, rate: float, n: int, cap: int) -> tuple[np.ndarray, np.ndarray]:
    """n encounters separating at `rate` per 1000 joint steps, censored at `cap` steps."""
    raw = np.ceil(rng.exponential(1000 / rate, n))
    return np.minimum(raw, cap), raw <= cap


@pytest.mark.parametrize("method", ["lr", "exact"])
@pytest.mark.parametrize(
    ("rate", "cap", "n"), [(1.3, 2000, 200), (1.0, 500, 200), (0.05, 2000, 200)]
)
def test_interval_covers_the_true_rate_about_95_percent(method, rate, cap, n):
    rng = np.random.default_rng(15)
    replications = 600
    hits = 0
    for _ in range(replications):
        iv = exponential_rate(*encounters(rng, rate, n, cap), method=method)
        hits += iv.low <= rate <= iv.high
    # binomial sd of the coverage is 0.009 at 600 replications; the exact interval is
    # conservative (at least 95 %), the likelihood-ratio one near nominal
    assert 0.925 <= hits / replications <= (0.985 if method == "exact" else 0.975)


def test_censoring_is_handled_and_ignoring_it_biases_the_rate():
    rate, cap = 1.0, 500  # only 39 % of the pairs separate before the cap
    t, seen = encounters(np.random.default_rng(3), rate, 20000, cap)
    ours = exponential_rate(t, seen)
    assert ours.low <= rate <= ours.high
    assert abs(ours.estimate / rate - 1) < 0.05
    dropped = 1000 / t[seen].mean()  # the censored encounters left out
    as_events = 1000 * len(t) / t.sum()  # every capped encounter counted as a separation
    assert dropped > 3 * rate and as_events > 2 * rate
    assert dropped > ours.high and as_events > ours.high


def test_no_separation_gives_zero_with_the_textbook_upper_bounds():
    t, seen = np.full(100, 2000.0), np.zeros(100, bool)  # 200000 steps at risk
    lr, exact = exponential_rate(t, seen, "lr"), exponential_rate(t, seen, "exact")
    assert lr.estimate == exact.estimate == lr.low == exact.low == 0.0
    assert lr.high == pytest.approx(1000 * 3.841459 / 2 / 2e5, rel=1e-6)
    assert exact.high == pytest.approx(1000 * -math.log(0.025) / 2e5, rel=1e-6)


def test_kaplan_meier_on_handmade_data():
    # deaths at 1, 3; censored at 2 and 4; ties at 2 (one death, one censored)
    times, seen = [1, 2, 2, 3, 4], [True, True, False, True, False]
    event_times, s, low, high = kaplan_meier(times, seen)
    assert event_times.tolist() == [1, 2, 3]
    expected = [4 / 5, 4 / 5 * 3 / 4, 4 / 5 * 3 / 4 * 1 / 2]
    assert s == pytest.approx(expected)
    # Greenwood at t = 1: 1 / (5 * 4); log(-log) band S^exp(+-1.96 sqrt(v) / |log S|)
    spread = 1.959964 * math.sqrt(1 / 20) / abs(math.log(0.8))
    assert (low[0], high[0]) == pytest.approx((0.8 ** math.exp(spread), 0.8 ** math.exp(-spread)))
    assert (low < s).all() and (s < high).all()
    assert km_median(times, seen).estimate == 3.0
    assert km_median([1, 2, 3, 4], [True] * 4).estimate == 2.0  # S is exactly 1/2 at 2


def test_km_median_interval_covers_the_exponential_median_and_inf_beyond_the_cap():
    rate, rng = 1.3, np.random.default_rng(5)
    truth = 1000 * math.log(2) / rate  # 533 steps, the cap at 600: S(cap) = 0.46
    hits, replications = 0, 300
    for _ in range(replications):
        median = km_median(*encounters(rng, rate, 300, 600))
        hits += median.low <= truth <= median.high
        assert median.low <= median.estimate <= median.high
    assert 0.91 <= hits / replications <= 0.985
    slow = km_median(*encounters(np.random.default_rng(6), 0.1, 300, 2000))  # S(cap) = 0.82
    assert slow.estimate == slow.high == math.inf


def _grid(rng, mixed_rate: float, equal_rate: float, n: int, cap: int) -> dict:
    return {
        (a, b): encounters(rng, mixed_rate if a != b else equal_rate, n, cap)
        for a in WEIGHTS
        for b in WEIGHTS
    }


def test_ratio_of_two_known_rates_is_recovered():
    cells = _grid(np.random.default_rng(7), 2.0, 1.0, 400, 2000)
    delta = mixed_equal_ratio(cells)
    boot = mixed_equal_ratio(cells, method="bootstrap", seed=1, n_boot=1000)
    assert delta.n == boot.n == 9 * 400 and delta.estimate == boot.estimate
    for iv in (delta, boot):
        assert iv.low <= 2.0 <= iv.high and iv.low > 1.0  # tells 2 from no difference
    assert boot.low == pytest.approx(delta.low, rel=0.05)
    assert boot.high == pytest.approx(delta.high, rel=0.05)
    assert mixed_equal_ratio(cells, "bootstrap", seed=1, n_boot=1000) == boot  # seeded


def test_ratio_interval_coverage():
    rng = np.random.default_rng(8)
    hits, replications = 0, 300
    for _ in range(replications):
        iv = mixed_equal_ratio(_grid(rng, 1.55, 1.14, 200, 2000))
        hits += iv.low <= 1.55 / 1.14 <= iv.high
    assert 0.91 <= hits / replications <= 0.985


def test_cell_hazards_from_rows():
    rows = [(0.5, 1.5, 100, True), (0.5, 1.5, 300, False), (1.0, 1.0, 50, True)]
    cells = group_encounters(rows)
    assert list(cells) == [(0.5, 1.5), (1.0, 1.0)]
    out = cell_hazards(cells)
    h = out[(0.5, 1.5)]
    assert (h.n, h.events, h.exposure) == (2, 1, 400.0)
    assert h.rate.estimate == pytest.approx(2.5)  # 1 separation in 400 steps, per 1000
    assert out[(1.0, 1.0)].median.estimate == 50.0
    rows = hazard_rows(out)
    assert [(r["w1"], r["w2"], r["events"], r["censored"]) for r in rows] == [
        (0.5, 1.5, 1, 1),
        (1.0, 1.0, 1, 0),
    ]
    assert rows[0]["hazard_per_1000"] == pytest.approx(2.5)
    assert rows[0]["median_steps"] == 100.0  # S(100) = 1/2: the median is where S <= 1/2


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: exponential_rate([10, -1], [True, False]), "times must be >= 0"),
        (lambda: exponential_rate([], []), "no encounters"),
        (lambda: exponential_rate([1.0, math.nan], [True, True]), "times must be finite"),
        (lambda: exponential_rate([1, 2], [True]), "2 times but 1 observed"),
        (lambda: exponential_rate([0, 0], [False, False]), "total exposure is 0"),
        (lambda: exponential_rate([1, 2], [True, False], method="wald"), "method must be"),
        (lambda: cell_hazards({(0.5, 1.0): ([], [])}), r"cell \(0.5, 1.0\): no encounters"),
        (lambda: cell_hazards({}), "no cells"),
        (lambda: mixed_equal_ratio({(1.0, 1.0): ([5], [True])}), "needs mixed"),
        (
            lambda: mixed_equal_ratio({(1.0, 1.0): ([5], [False]), (0.5, 1.0): ([5], [True])}),
            "needs separations",
        ),
        (
            lambda: mixed_equal_ratio(
                {(1.0, 1.0): ([5], [True]), (0.5, 1.0): ([5], [True])}, "bootstrap", n_boot=10
            ),
            "n_boot must be",
        ),
    ],
)
def test_bad_input_is_a_one_line_value_error(call, message):
    with pytest.raises(ValueError, match=message) as info:
        call()
    assert "\n" not in str(info.value)
