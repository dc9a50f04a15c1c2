"""Weight policies that hand the episode unusable values, for tests/test_hostile_policies.py.

Loaded as `--mode hostile_policies:ClassName` with this folder on PYTHONPATH (pytest puts it
there). Each is APF (weight 1.0) until `BAD_STEP`, then misbehaves in episode `BAD_EPISODE`.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

BAD_STEP = 5
BAD_EPISODE = 1  # the second episode of a batch (the first when the batch has one)


class Apf:
    def __init__(self, scenario: Any, n_episodes: int, rngs: Any = ()) -> None:
        self.n_episodes, self.n_robots = n_episodes, scenario.n_robots
        self.n_targets = scenario.n_targets
        self.weights = np.ones((n_episodes, scenario.n_robots))
        self.step = -1

    def update(self, readings: Any) -> Any:
        self.step += 1
        return self.bad() if self.step >= BAD_STEP else self.weights

    def bad(self) -> Any:
        return self.weights

    @property
    def episode(self) -> int:
        return min(BAD_EPISODE, self.n_episodes - 1)


class NaNWeights(Apf):
    def bad(self) -> Any:
        w = self.weights.copy()
        w[self.episode, 1] = np.nan
        return w


class InfWeights(Apf):
    def bad(self) -> Any:
        w = self.weights.copy()
        w[self.episode, 0] = np.inf
        return w


class NaNTargetWeights(Apf):
    """Per-target weights (as all-adjust's scope "target"), NaN for one robot."""

    @property
    def target_weights(self) -> np.ndarray:
        w = np.ones((self.n_episodes, self.n_robots, self.n_targets))
        if self.step >= BAD_STEP:
            w[self.episode, 0, 0] = -np.inf
        return w


class WrongShape(Apf):
    def bad(self) -> Any:
        return np.ones(self.n_robots)


class StringWeights(Apf):
    def bad(self) -> Any:
        return np.full((self.n_episodes, self.n_robots), "heavy")


class NoneWeights(Apf):
    def bad(self) -> Any:
        return None


class Raises(Apf):
    def bad(self) -> Any:
        raise ZeroDivisionError("the policy's own bug")


class Exits(Apf):
    def bad(self) -> Any:
        sys.exit(3)


class NaNReport(Apf):
    def report(self) -> list[dict[str, Any]]:
        return [{"my_score": float("nan")} for _ in range(self.n_episodes)]


class ReservedReport(Apf):
    """A report that would overwrite the row's seed: refused before the first step."""

    def report(self) -> list[dict[str, Any]]:
        return [{"seed": 7} for _ in range(self.n_episodes)]
