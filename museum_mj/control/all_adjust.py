"""The all-adjust heuristic (the paper's Section 5.1, after Parker's A-CMOMMT).

The paper: "if a robot detects a target and finds that some other robots are near to that
target, it will decrease the weight of the attractive force to the target", with the
All-adjust Weight Decrease Ratio (AWDR) 0.95. A robot that shares a target with another
robot lowers its attraction to it, so one of them lets go and the pair spreads out.

A robot is *crowded on* a target when it senses the target and another robot it senses lies
within `robot_near_target` m of that target (by default the sensing range: close enough to
observe that target too), measured in its own frame. An *encounter* is a maximal run of
consecutive control steps in which the robot is crowded on that target. The open choices are
parameters of `params.AllAdjustParams`:

- `rule`: "per-encounter" multiplies the weight by the AWDR once, at the first step of each
  encounter; "per-step" at every crowded step;
- `scope`: "target" keeps one weight per (robot, target) and scales each target's attraction
  by its own weight; "robot" keeps one weight per robot for all its targets (a robot crowded
  on any target is crowded; with rule "per-encounter" its weight decreases once in each step
  in which one of its encounters begins);
- `recovery`: "on-loss" resets the weight on a target to 1.0 once that target is out of range
  (scope "robot": once no target is in range); "per-step" divides the weight by the AWDR in
  every step that is not crowded (for that target, with scope "target"), up to 1.0.

The weight never falls below `min_weight`. Targets are told apart by their slot in the
readings (slot m is target m for every robot), so a per-target weight follows its target.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from museum_mj.sim.scenario import Scenario
from museum_mj.sim.sensing import Readings


def crowded_on_targets(readings: Readings, distance: float) -> np.ndarray:
    """(E, R, M) bool: robot r senses target m and another sensed robot within `distance` m
    of it."""
    gap = readings.robot_xy[..., :, None, :] - readings.target_xy[..., None, :, :]  # (E,R,R,M,2)
    near = np.hypot(gap[..., 0], gap[..., 1]) <= distance
    pair = readings.robot_seen[..., :, None] & readings.target_seen[..., None, :]
    return (near & pair).any(axis=-2)


def robot_near_sensed_target(readings: Readings, distance: float) -> np.ndarray:
    """(E, R) bool: the robot senses a target and another robot within `distance` m of it."""
    return crowded_on_targets(readings, distance).any(axis=-1)


def nearest_target_weight(readings: Readings, target_weights: np.ndarray) -> np.ndarray:
    """(E, R): each robot's weight on its nearest sensed target, 1.0 when it senses none."""
    xy, seen = readings.target_xy, readings.target_seen
    d = np.where(seen, np.hypot(xy[..., 0], xy[..., 1]), np.inf)
    nearest = np.take_along_axis(target_weights, d.argmin(axis=-1)[..., None], axis=-1)[..., 0]
    return np.where(seen.any(axis=-1), nearest, 1.0)


class AllAdjust:
    """All-adjust heuristic for a batch of episodes (see the module docstring).

    Attributes:
        weights: (E, R) the weight each robot puts on its targets; with scope "target", its
            weight on its nearest sensed target (1.0 when it senses none), for traces and
            videos.
        target_weights: (E, R, M) the per-target weights with scope "target" (what the APF
            uses), None with scope "robot".
    """

    def __init__(
        self,
        scenario: Scenario,
        n_episodes: int,
        rngs: Sequence[np.random.Generator] = (),
    ):
        self.p = scenario.all_adjust
        shape = (n_episodes, scenario.n_robots)
        self.per_target = self.p.scope == "target"
        self.weights = np.ones(shape)
        self.target_weights: np.ndarray | None = (
            np.ones((*shape, scenario.n_targets)) if self.per_target else None
        )
        self._crowded = np.zeros((*shape, scenario.n_targets), dtype=bool)

    def update(self, readings: Readings) -> np.ndarray:
        p = self.p
        crowded = crowded_on_targets(readings, p.robot_near_target)  # (E, R, M)
        began = crowded & ~self._crowded  # first step of an encounter
        self._crowded = crowded
        if self.per_target:
            w = self.target_weights
            lost = ~readings.target_seen
        else:
            w = self.weights
            began, crowded = began.any(axis=-1), crowded.any(axis=-1)
            lost = ~readings.target_seen.any(axis=-1)
        decrease = crowded if p.rule == "per-step" else began
        ratio = p.decrease_ratio
        lowered = np.maximum(w * ratio, p.min_weight)
        if p.recovery == "per-step":
            recovered = np.minimum(w / ratio, 1.0)
            if p.rule == "per-step":
                w = np.where(decrease, lowered, recovered)
            else:  # later steps of an encounter hold the weight
                w = np.where(decrease, lowered, np.where(crowded, w, recovered))
        else:  # on-loss: decrease, or back to 1.0 once out of range, else hold
            w = np.where(decrease, lowered, np.where(lost, 1.0, w))
        if self.per_target:
            self.target_weights = w
            self.weights = nearest_target_weight(readings, w)
        else:
            self.weights = w
        return self.weights
