"""Weight policies: the attraction weight each robot puts on the targets it senses.

Three policies, chosen by mode: `FixedWeight` (pure APF, weight 1.0), `AllAdjust` (the
heuristic of Parker's A-CMOMMT, the paper's Section 5.1) and `ConcurrentLearner` (the paper's
Sections 4.2 and 5.2). Each has `update(readings) -> (E, R) weights`, called once per control
step before the controller acts; each robot decides from its own readings only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from museum_mj.sim.scenario import AllAdjustParams, LearningParams
from museum_mj.sim.seeding import BlockNoise
from museum_mj.sim.sensing import Readings

MODES = ("apf", "all-adjust", "learning")


class WeightPolicy(Protocol):
    weights: np.ndarray

    def update(self, readings: Readings) -> np.ndarray: ...


class FixedWeight:
    """Pure APF: the attraction weight stays at `weight`."""

    def __init__(self, n_episodes: int, n_robots: int, weight: float = 1.0):
        self.weights = np.full((n_episodes, n_robots), weight)

    def update(self, readings: Readings) -> np.ndarray:
        return self.weights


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

    def __init__(self, n_episodes: int, n_robots: int, p: AllAdjustParams):
        self.p = p
        self.weights = np.ones((n_episodes, n_robots))

    def update(self, readings: Readings) -> np.ndarray:
        crowded = robot_near_sensed_target(readings, self.p.robot_near_target)
        ratio = self.p.decrease_ratio
        self.weights = np.where(
            crowded,
            np.maximum(self.weights * ratio, self.p.min_weight),
            np.minimum(self.weights / ratio, 1.0),
        )
        return self.weights


class ConcurrentLearner:
    """The paper's learner: one independent table per robot, nothing shared.

    State: (number of other robots sensed, number of targets sensed), each clipped at
    `max_count`. Actions: the weights in `actions`. Every state-action value starts at
    `initial_value`. Each step the value of the pair in force during the step just taken
    (previous state, current action) is increased by that step's reward, observed now
    (`credit="previous"`; with `credit="current"` the reward goes instead to the current state
    and the action chosen in it, the other reading of the paper's "current state-action"):

        Reward_TT = +0.005 if a target is in range now,
        Reward_NR = -0.01  if another robot is within `nearby` m now,
        Reward_SC = (m - a) * 0.5 - (n - b) * 2.0 if the state changed,

    m, n the current target and robot counts and a, b the previous ones. The action is
    reselected when the state changes or after `reselect_steps` (N = 100) steps without a
    change: uniform noise in [-1, 1] is added to each action's value in the current state and
    the highest wins. The first step only selects.
    """

    def __init__(
        self,
        n_episodes: int,
        n_robots: int,
        p: LearningParams,
        generators: Sequence[np.random.Generator],
    ):
        self.p = p
        self.actions = np.asarray(p.actions, dtype=float)
        size = p.max_count + 1
        shape = (n_episodes, n_robots, size, size, len(self.actions))
        self.state_action_value = np.full(shape, p.initial_value)
        self.visits = np.zeros(shape[:-1], dtype=np.int64)
        self.action = np.zeros((n_episodes, n_robots), dtype=np.int64)
        self.state = np.zeros((n_episodes, n_robots, 2), dtype=np.int64)
        self.unchanged = np.zeros((n_episodes, n_robots), dtype=np.int64)
        self.started = False
        self.last_reward: dict[str, np.ndarray] = {}
        self._noise = BlockNoise(generators, (n_robots, len(self.actions)))
        self._e, self._r = np.meshgrid(np.arange(n_episodes), np.arange(n_robots), indexing="ij")

    @property
    def weights(self) -> np.ndarray:
        return self.actions[self.action]

    def observe(self, readings: Readings) -> np.ndarray:
        """(E, R, 2) state: (robots sensed, targets sensed), clipped."""
        counts = np.stack([readings.n_robots_seen, readings.n_targets_seen], axis=-1)
        return np.minimum(counts, self.p.max_count)

    def rewards(self, readings: Readings, state: np.ndarray) -> dict[str, np.ndarray]:
        """The reward terms of the step just taken, (E, R) each; they sum to the reward."""
        p = self.p
        d = np.hypot(readings.robot_xy[..., 0], readings.robot_xy[..., 1])
        near = (readings.robot_seen & (d <= p.nearby)).any(axis=-1)
        changed = (state != self.state).any(axis=-1)
        delta = state - self.state
        sc = (
            delta[..., 1] * p.reward_state_change_targets
            - delta[..., 0] * p.reward_state_change_robots
        )
        return {
            "track_target": np.where(readings.n_targets_seen > 0, p.reward_track_target, 0.0),
            "near_robot": np.where(near, p.reward_near_robot, 0.0),
            "state_change": np.where(changed, sc, 0.0),
        }

    def update(self, readings: Readings, noise: np.ndarray | None = None) -> np.ndarray:
        """One step of learning and action selection; returns the (E, R) weights to use.

        `noise` (E, R, A) in [0, 1) replaces this step's random draw (for scripted tests).
        """
        noise = self._noise.next() if noise is None else noise
        state = self.observe(readings)
        e, r = self._e, self._r
        q = self.state_action_value
        reward = None
        if not self.started:
            reselect = np.ones(state.shape[:-1], dtype=bool)
            self.started = True
        else:
            terms = self.rewards(readings, state)
            self.last_reward = terms
            reward = terms["track_target"] + terms["near_robot"] + terms["state_change"]
            s = self.state
            if self.p.credit == "previous":
                q[e, r, s[..., 0], s[..., 1], self.action] += reward
            changed = (state != s).any(axis=-1)
            self.unchanged = np.where(changed, 0, self.unchanged + 1)
            reselect = changed | (self.unchanged >= self.p.reselect_steps)
            self.unchanged = np.where(reselect, 0, self.unchanged)
        values = q[e, r, state[..., 0], state[..., 1]]  # (E, R, A)
        explored = values + (2 * noise - 1) * self.p.exploration
        self.action = np.where(reselect, explored.argmax(axis=-1), self.action)
        if reward is not None and self.p.credit == "current":
            q[e, r, state[..., 0], state[..., 1], self.action] += reward
        self.visits[e, r, state[..., 0], state[..., 1]] += 1
        self.state = state
        return self.weights

    def preferred_weights(self) -> np.ndarray:
        """(E, R, S, S) the weight each robot prefers in each state (highest value, no noise);
        NaN for states never visited or whose highest value is shared by several actions."""
        values = self.state_action_value
        best = self.actions[values.argmax(axis=-1)]
        unique = (values == values.max(axis=-1, keepdims=True)).sum(axis=-1) == 1
        return np.where((self.visits > 0) & unique, best, np.nan)
