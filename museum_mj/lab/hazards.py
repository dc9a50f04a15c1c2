"""Separation hazards from censored encounter times (issue 15).

An encounter is a pair of robots that starts on one target and runs until the pair separates
or a cap of joint (control) steps: its time is the steps to the separation, `observed` False
when the cap came first (right-censored at the cap). Per cell (w1, w2) of fixed weights:

- `exponential_rate`: the exponential (constant hazard) MLE, events / total exposure, per 1000
  joint steps, with the likelihood-ratio 95 % interval (the set of rates whose log-likelihood
  d log(h) - h T lies within chi2(1, 0.95) / 2 of the maximum; at 0 events [0, 1.92 / T]) or
  the exact Poisson (Garwood, chi-square) interval, which is conservative. Censoring enters
  exactly: a censored encounter adds its steps to the exposure and no event. Dropping the
  censored encounters, or counting them as separations, biases the rate upward.
- `kaplan_meier` / `km_median`: the Kaplan-Meier curve and its median, with the
  Brookmeyer-Crowley interval from the log(-log) Greenwood band (lifelines' default band;
  tests/test_hazards.py checks the formulas on handmade data). A median beyond the cap is
  `inf`: more than half the pairs were still together when the cap came.
- `mixed_equal_ratio`: the mean hazard of the cells w1 != w2 over the mean of the cells
  w1 == w2, with a delta-method interval on the log of the ratio (var h_i = d_i / T_i^2) or a
  seeded bootstrap of encounters within cells.

Why not lifelines: against lifelines 0.30.3's KaplanMeierFitter on 200 censored exponential
samples (5-300 encounters, caps 200-2000 steps or none) this curve and band agree to 5e-15
and the median intervals are equal; the median itself differs only where S is exactly 1/2 at
an event time (lifelines takes the next time, S < 1/2; here the usual S <= 1/2). lifelines
would add pandas, autograd, autograd-gamma and formulaic, and takes 1.8 s to import.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize
from scipy import stats as _scipy

from museum_mj.lab.stats import LEVEL, Interval

PER = 1000.0  # hazards are reported per this many joint steps
Cell = tuple[float, float]  # (w1, w2): the two robots' fixed attraction weights


def checked(times: Sequence[float], observed: Sequence[bool], what: str = "cell") -> tuple:
    """times (joint steps, >= 0, finite) and observed (bool) as arrays; ValueError otherwise."""
    t = np.asarray(times, dtype=float).reshape(-1)
    o = np.asarray(observed).reshape(-1)
    if len(t) == 0:
        raise ValueError(f"{what}: no encounters (an empty cell has no hazard)")
    if len(o) != len(t):
        raise ValueError(f"{what}: {len(t)} times but {len(o)} observed flags")
    if o.dtype != bool and not np.isin(o, (0, 1)).all():
        raise ValueError(f"{what}: observed flags must be True/False, got {o[:5].tolist()}")
    if not np.isfinite(t).all():
        raise ValueError(f"{what}: times must be finite, got {t[~np.isfinite(t)][:3].tolist()}")
    if (t < 0).any():
        raise ValueError(f"{what}: times must be >= 0 joint steps, got {t[t < 0][:3].tolist()}")
    if t.sum() <= 0:
        raise ValueError(f"{what}: total exposure is 0 joint steps (no time at risk)")
    return t, o.astype(bool)


def _lr_bounds(events: int, q: float) -> tuple[float, float]:
    """The expected counts x = h T with d log(x / d) - (x - d) >= -q / 2 (d = events)."""
    if events == 0:
        return 0.0, q / 2
    d = float(events)

    def drop(x: float) -> float:
        return d * math.log(x / d) - (x - d) + q / 2

    low = optimize.brentq(drop, d * 1e-12, d)
    high_end = d + q + 2 * math.sqrt(q * d) + 1.0
    while drop(high_end) > 0:
        high_end *= 2
    return low, optimize.brentq(drop, d, high_end)


def exponential_rate(
    times: Sequence[float], observed: Sequence[bool], method: str = "lr", per: float = PER
) -> Interval:
    """Hazard per `per` joint steps: events / exposure with its 95 % interval; n encounters.

    method "lr": likelihood-ratio interval; "exact": Garwood chi-square interval (>= 95 %).
    """
    t, o = checked(times, observed)
    events, exposure = int(o.sum()), float(t.sum())
    if method == "lr":
        low, high = _lr_bounds(events, float(_scipy.chi2.ppf(LEVEL, 1)))
    elif method == "exact":
        a = 1 - LEVEL
        low = 0.0 if events == 0 else float(_scipy.chi2.ppf(a / 2, 2 * events)) / 2
        high = float(_scipy.chi2.ppf(1 - a / 2, 2 * events + 2)) / 2
    else:
        raise ValueError(f"method must be 'lr' or 'exact', got {method!r}")
    scale = per / exposure
    return Interval(events * scale, low * scale, high * scale, len(t))


def kaplan_meier(times: Sequence[float], observed: Sequence[bool]) -> tuple:
    """(event times, S(t) just after each, lower, upper of the 95 % log(-log) Greenwood band)."""
    t, o = checked(times, observed)
    event_times, deaths = np.unique(t[o], return_counts=True)
    at_risk = len(t) - np.searchsorted(np.sort(t), event_times, side="left")
    survival = np.cumprod(1 - deaths / at_risk)
    with np.errstate(divide="ignore", invalid="ignore"):
        greenwood = np.cumsum(deaths / (at_risk * (at_risk - deaths)))
        z = _scipy.norm.ppf((1 + LEVEL) / 2)
        spread = z * np.sqrt(greenwood) / np.abs(np.log(survival))
        low = np.where(survival > 0, survival ** np.exp(spread), 0.0)
        high = np.where(survival > 0, survival ** np.exp(-spread), 0.0)
    low = np.nan_to_num(low, nan=0.0)
    high = np.nan_to_num(high, nan=survival)
    return event_times, survival, low, high


def km_median(times: Sequence[float], observed: Sequence[bool]) -> Interval:
    """Kaplan-Meier median in joint steps with its 95 % interval; inf where S stays > 0.5."""
    event_times, survival, low, high = kaplan_meier(times, observed)

    def first_at_half(curve: np.ndarray) -> float:
        hit = np.flatnonzero(curve <= 0.5 + 1e-9)  # a product of n fractions that is 1/2
        return float(event_times[hit[0]]) if len(hit) else math.inf

    return Interval(
        first_at_half(survival),
        first_at_half(low),
        first_at_half(high),
        len(np.asarray(times).reshape(-1)),
    )


@dataclass(frozen=True)
class CellHazard:
    """One cell's encounters: n, separations (events), exposure (joint steps), the hazard
    per 1000 joint steps and the Kaplan-Meier median (joint steps), each with its interval."""

    cell: Cell
    n: int
    events: int
    exposure: float
    rate: Interval
    median: Interval


def group_encounters(rows: Iterable[tuple[float, float, float, bool]]) -> dict:
    """(w1, w2, time, observed) rows -> {(w1, w2): (times, observed)}, in first-seen order."""
    cells: dict[Cell, tuple[list, list]] = defaultdict(lambda: ([], []))
    for w1, w2, time, seen in rows:
        cells[(float(w1), float(w2))][0].append(time)
        cells[(float(w1), float(w2))][1].append(seen)
    return dict(cells)


def cell_hazards(
    cells: Mapping[Cell, tuple[Sequence[float], Sequence[bool]]], method: str = "lr"
) -> dict[Cell, CellHazard]:
    """Per cell: the exponential MLE hazard and the Kaplan-Meier median (see module doc)."""
    if not cells:
        raise ValueError("no cells given")
    out = {}
    for cell, (times, observed) in cells.items():
        t, o = checked(times, observed, what=f"cell {cell}")
        out[cell] = CellHazard(
            cell,
            len(t),
            int(o.sum()),
            float(t.sum()),
            exponential_rate(t, o, method),
            km_median(t, o),
        )
    return out


def hazard_rows(hazards: Mapping[Cell, CellHazard]) -> list[dict]:
    """One summary.csv row per cell: weights, counts, exposure (joint steps), the hazard per
    1000 joint steps and the Kaplan-Meier median (joint steps; inf beyond the cap)."""
    return [
        {
            "w1": h.cell[0],
            "w2": h.cell[1],
            "n": h.n,
            "events": h.events,
            "censored": h.n - h.events,
            "exposure_steps": h.exposure,
            "hazard_per_1000": h.rate.estimate,
            "hazard_low": h.rate.low,
            "hazard_high": h.rate.high,
            "median_steps": h.median.estimate,
            "median_low": h.median.low,
            "median_high": h.median.high,
        }
        for h in hazards.values()
    ]


def _split(cells: Mapping[Cell, object]) -> tuple[list[Cell], list[Cell]]:
    mixed = [c for c in cells if c[0] != c[1]]
    equal = [c for c in cells if c[0] == c[1]]
    if not mixed or not equal:
        raise ValueError(f"the ratio needs mixed (w1 != w2) and equal cells, got {list(cells)}")
    return mixed, equal


def mixed_equal_ratio(
    cells: Mapping[Cell, tuple[Sequence[float], Sequence[bool]]],
    method: str = "delta",
    seed: int = 0,
    n_boot: int = 2000,
) -> Interval:
    """Mean hazard of the cells w1 != w2 over the mean of the cells w1 == w2, 95 % interval.

    method "delta": delta method on log(ratio), var(h_i) = d_i / T_i^2 (needs >= 1 event on
    each side); "bootstrap": percentile interval over n_boot resamplings of the encounters
    within every cell, with numpy's generator seeded by `seed`. n: the encounters used.
    """
    data = {c: checked(t, o, what=f"cell {c}") for c, (t, o) in cells.items()}
    mixed, equal = _split(data)
    n = sum(len(t) for t, _ in data.values())
    events = {c: float(o.sum()) for c, (_, o) in data.items()}
    exposure = {c: float(t.sum()) for c, (t, _) in data.items()}

    def mean_rate(group: list[Cell]) -> float:
        return float(np.mean([events[c] / exposure[c] for c in group]))

    m_mix, m_eq = mean_rate(mixed), mean_rate(equal)
    ratio = m_mix / m_eq if m_eq > 0 else math.inf
    if method == "delta":
        if m_mix == 0 or m_eq == 0:
            raise ValueError("delta method needs separations in both the mixed and equal cells")

        def rel_var(group: list[Cell], mean: float) -> float:
            return sum(events[c] / exposure[c] ** 2 for c in group) / len(group) ** 2 / mean**2

        half = _scipy.norm.ppf((1 + LEVEL) / 2) * math.sqrt(
            rel_var(mixed, m_mix) + rel_var(equal, m_eq)
        )
        return Interval(ratio, ratio * math.exp(-half), ratio * math.exp(half), n)
    if method != "bootstrap":
        raise ValueError(f"method must be 'delta' or 'bootstrap', got {method!r}")
    if n_boot < 100:
        raise ValueError(f"n_boot must be >= 100 for a 95 % percentile interval, got {n_boot}")
    rng = np.random.default_rng(seed)
    boot = {}
    for c, (t, o) in data.items():
        chunk = max(1, 2_000_000 // len(t))  # resamplings at a time: memory stays ~16 MB
        parts = []
        for start in range(0, n_boot, chunk):
            pick = rng.integers(0, len(t), size=(min(chunk, n_boot - start), len(t)))
            parts.append(o[pick].sum(axis=1) / t[pick].sum(axis=1))
        boot[c] = np.concatenate(parts)
    top = np.mean([boot[c] for c in mixed], axis=0)
    bottom = np.mean([boot[c] for c in equal], axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(bottom > 0, top / bottom, np.inf)
    low, high = np.quantile(ratios, [(1 - LEVEL) / 2, (1 + LEVEL) / 2])
    return Interval(ratio, float(low), float(high), n)
