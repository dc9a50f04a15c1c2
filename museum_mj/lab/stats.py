"""Statistics a reviewer accepts: 95 % intervals on means, seed-paired differences, and
Wilson intervals with an exact binomial test for rates.

Means: Student-t interval over episodes. Mode against mode: the same seeds run every mode, so
the difference is taken seed by seed (a paired t interval), which removes the variation that
start poses and target paths share. Rates (draws): Wilson score interval, and an exact
binomial test of the rate against a chance level.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats as _scipy

LEVEL = 0.95


@dataclass(frozen=True)
class Interval:
    """An estimate with its 95 % interval [low, high] and the sample size n."""

    estimate: float
    low: float
    high: float
    n: int

    @property
    def half_width(self) -> float:
        return (self.high - self.low) / 2

    def above(self, value: float = 0.0) -> bool:
        """The whole interval lies above `value`."""
        return self.low > value

    def below(self, value: float = 0.0) -> bool:
        return self.high < value

    def text(self, digits: int = 1) -> str:
        return f"{self.estimate:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def mean_interval(values: Sequence[float]) -> Interval:
    """Mean and t interval; NaN bounds for fewer than 2 values."""
    a = np.asarray(values, dtype=float)
    n = len(a)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    mean = float(a.mean())
    if n < 2:
        return Interval(mean, math.nan, math.nan, n)
    half = float(_scipy.t.ppf((1 + LEVEL) / 2, n - 1) * a.std(ddof=1) / math.sqrt(n))
    return Interval(mean, mean - half, mean + half, n)


def paired_difference(a: dict[int, float], b: dict[int, float]) -> Interval:
    """Mean of a[seed] - b[seed] over the seeds both have, with its paired t interval."""
    seeds = sorted(set(a) & set(b))
    return mean_interval([a[s] - b[s] for s in seeds])


def wilson(successes: int, n: int) -> Interval:
    """Rate successes / n with its Wilson score interval."""
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    z = float(_scipy.norm.ppf((1 + LEVEL) / 2))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # clamped to [0, 1] and to the rate itself: at 0 or n successes rounding would
    # otherwise leave the bound a few ulps off the rate (0 / n with a low bound above 0)
    return Interval(p, max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half)), n)


def binomial_p(successes: int, n: int, chance: float, alternative: str = "less") -> float:
    """Exact binomial test p-value of the rate against `chance` ('less', 'greater', 'two-sided')."""
    if n == 0:
        return math.nan
    return float(_scipy.binomtest(successes, n, chance, alternative=alternative).pvalue)


def rate_difference(s1: int, n1: int, s2: int, n2: int) -> Interval:
    """Rate 1 minus rate 2 with a Newcombe (Wilson-based) interval."""
    if n1 == 0 or n2 == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    a, b = wilson(s1, n1), wilson(s2, n2)
    d = a.estimate - b.estimate
    low = d - math.sqrt((a.estimate - a.low) ** 2 + (b.high - b.estimate) ** 2)
    high = d + math.sqrt((a.high - a.estimate) ** 2 + (b.estimate - b.low) ** 2)
    return Interval(d, low, high, min(n1, n2))
