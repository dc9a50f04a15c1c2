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


class RecordedWeights:
    """Weights drawn at random from the paper's actions (from its own fixed stream, not the
    episode's), keeping every reading it was handed and the paper's reward terms of every step,
    so that a test can replay the episode through the env and compare them. `instances` holds
    every policy built, the last one last."""

    instances: list[RecordedWeights] = []

    def __init__(
        self, scenario: Any, n_episodes: int, rngs: Sequence[np.random.Generator] = ()
    ) -> None:
        from museum_mj.control.learner import learner_state, reward_terms

        self._learner_state, self._reward_terms = learner_state, reward_terms
        self.p = scenario.learning
        self.actions = np.asarray(self.p.actions, dtype=float)
        self.shape = (n_episodes, scenario.n_robots)
        self.rng = np.random.default_rng(2026)
        self.chosen: list[np.ndarray] = []  # (E, R) action index per update
        self.seen: list[tuple[np.ndarray, np.ndarray]] = []  # the readings, `stacked()`
        self.rewards: list[dict[str, np.ndarray]] = []  # terms of the step before each update
        self._state: np.ndarray | None = None
        self.weights = np.ones(self.shape)
        RecordedWeights.instances.append(self)

    def update(self, readings: Any) -> np.ndarray:
        xy, seen = readings.stacked()
        self.seen.append((xy.copy(), seen.copy()))
        state = self._learner_state(readings, self.p.max_count)
        if self._state is not None:
            self.rewards.append(self._reward_terms(readings, state, self._state, self.p))
        self._state = state
        chosen = self.rng.integers(len(self.actions), size=self.shape)
        self.chosen.append(chosen)
        self.weights = self.actions[chosen]
        return self.weights
