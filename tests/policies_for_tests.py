"""Weight policies a researcher might write, outside the package, for the sweep/report tests.

Loaded as `--mode policies_for_tests:ClassName` with this folder on PYTHONPATH.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np


class HalfWeight:
    """Attraction weight 0.5 always; reports its weight and step count per episode."""

    weight = 0.5

    def __init__(
        self, scenario: Any, n_episodes: int, rngs: Sequence[np.random.Generator] = ()
    ) -> None:
        self.weights = np.full((n_episodes, scenario.n_robots), self.weight)
        self.steps = 0

    def update(self, readings: Any) -> np.ndarray:
        self.steps += 1
        return self.weights

    def report(self) -> list[dict[str, Any]]:
        n = self.weights.shape[0]
        return [{"half_weight": {"weight": self.weight, "updates": self.steps}} for _ in range(n)]


class DoubleWeight(HalfWeight):
    """Attraction weight 1.5 always (a second user mode, for reports with many modes)."""

    weight = 1.5


class SlowWeight:
    """Weight 1.0, sleeping 3 ms per control step: a sweep slow enough to interrupt on cue,
    without using the CPU (results are those of `apf`, deterministic per seed)."""

    delay_s = 0.003

    def __init__(
        self, scenario: Any, n_episodes: int, rngs: Sequence[np.random.Generator] = ()
    ) -> None:
        self.weights = np.ones((n_episodes, scenario.n_robots))

    def update(self, readings: Any) -> np.ndarray:
        time.sleep(self.delay_s)
        return self.weights
