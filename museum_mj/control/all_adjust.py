"""The all-adjust heuristic (the paper's Section 5.1, after Parker's A-CMOMMT).

A robot that shares a target with another robot lowers the weight of its attraction, so one
of them lets go and the pair spreads out.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from museum_mj.sim.scenario import Scenario
from museum_mj.sim.sensing import Readings


def robot_near_sensed_target(readings: Readings, distance: float) -> np.ndarray:
    """(E, R) bool: the robot senses a target and another robot within `distance` m of it."""
    gap = readings.robot_xy[..., :, None, :] - readings.target_xy[..., None, :, :]  # (E,R,R,M,2)
    near = np.hypot(gap[..., 0], gap[..., 1]) <= distance
    pair = readings.robot_seen[..., :, None] & readings.target_seen[..., None, :]
    return (near & pair).any(axis=(-1, -2))


class AllAdjust:
    """All-adjust heuristic, per control step (not per event).

    In each step in which a robot senses a target and another robot within
    `robot_near_target` m of that target, its weight is multiplied by the All-adjust Weight
    Decrease Ratio (0.95), down to `min_weight`. In any other step it recovers by dividing
    by the same ratio, up to 1.0: the robot drifts away from a shared target and returns to
    full attraction once it is alone again.
    """

    def __init__(
        self,
        scenario: Scenario,
        n_episodes: int,
        rngs: Sequence[np.random.Generator] = (),
    ):
        self.p = scenario.all_adjust
        self.weights = np.ones((n_episodes, scenario.n_robots))

    def update(self, readings: Readings) -> np.ndarray:
        crowded = robot_near_sensed_target(readings, self.p.robot_near_target)
        ratio = self.p.decrease_ratio
        self.weights = np.where(
            crowded,
            np.maximum(self.weights * ratio, self.p.min_weight),
            np.minimum(self.weights / ratio, 1.0),
        )
        return self.weights
