"""The paper's concurrent learner of the attraction weight (Sections 4.2 and 5.2)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from museum_mj.sim.limits import DRAWN_BYTES, check_memory
from museum_mj.sim.scenario import LearningParams, Scenario
from museum_mj.sim.seeding import BlockNoise
from museum_mj.sim.sensing import Readings


def learner_state(readings: Readings, max_count: int) -> np.ndarray:
    """(E, R, 2) int: each robot's (other robots sensed, targets sensed), each clipped at
    `max_count`: the paper's learning state."""
    counts = np.stack([readings.n_robots_seen, readings.n_targets_seen], axis=-1)
    return np.minimum(counts, max_count)


def reward_terms(
    readings: Readings, state: np.ndarray, previous: np.ndarray, p: LearningParams
) -> dict[str, np.ndarray]:
    """The paper's reward terms of the step just taken, (E, R) each; they sum to the reward.

    Args:
        readings: the readings after the step.
        state, previous: (E, R, 2) `learner_state` after and before the step.
        p: the learner's parameters (Reward_TT, Reward_NR and its `nearby` radius [m],
            Reward_SC's two factors).
    Returns:
        {"track_target": Reward_TT where a target is in range now, "near_robot": Reward_NR
        where another sensed robot is within `p.nearby` m now, "state_change": Reward_SC
        = (m - a) * targets factor - (n - b) * robots factor where the state changed}, 0
        elsewhere.
    """
    d = np.hypot(readings.robot_xy[..., 0], readings.robot_xy[..., 1])
    near = (readings.robot_seen & (d <= p.nearby)).any(axis=-1)
    changed = (state != previous).any(axis=-1)
    delta = state - previous
    sc = (
        delta[..., 1] * p.reward_state_change_targets - delta[..., 0] * p.reward_state_change_robots
    )
    return {
        "track_target": np.where(readings.n_targets_seen > 0, p.reward_track_target, 0.0),
        "near_robot": np.where(near, p.reward_near_robot, 0.0),
        "state_change": np.where(changed, sc, 0.0),
    }


class ConcurrentLearner:
    """The paper's learner: one independent table per robot, nothing shared.

    State: (number of other robots sensed, number of targets sensed), each clipped at
    `max_count`. Actions: the weights in `actions`. Every state-action value starts at
    `initial_value`. Each step the value of the pair in force during the step just taken
    (previous state, current action) is increased by that step's reward, observed now
    (`credit="previous"`; with `credit="current"` the reward goes instead to the current state
    and the action chosen in it, the other reading of the paper's "current state-action"):

        Reward_TT = +0.005 if a target is in range now,
        Reward_NR = -0.01  if another sensed robot is within `nearby` m now (by default
                           the sensing range: any detected robot is "nearby"),
        Reward_SC = (m - a) * 0.5 - (n - b) * 2.0 if the state changed,

    m, n the current target and robot counts and a, b the previous ones. The action is
    reselected when the state changes or after `reselect_steps` (N = 100) steps without a
    change: uniform noise in [-1, 1] is added to each action's value in the current state and
    the highest wins. The first step only selects.
    """

    def __init__(
        self,
        scenario: Scenario,
        n_episodes: int,
        rngs: Sequence[np.random.Generator],
    ):
        p = self.p = scenario.learning
        n_robots = scenario.n_robots
        if len(rngs) != n_episodes:
            raise ValueError(f"rngs: need one generator per episode, got {len(rngs)}")
        check_memory(scenario, n_episodes, self.memory_bytes(scenario, n_episodes))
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
        self._noise = BlockNoise(rngs, (n_robots, len(self.actions)))
        self._e, self._r = np.meshgrid(np.arange(n_episodes), np.arange(n_robots), indexing="ij")
        self._trace = LearningTrace(n_episodes, len(self.actions))

    @staticmethod
    def memory_bytes(scenario: Scenario, n_episodes: int) -> dict[str, int]:
        """Bytes of the value table, its visit counts and the report's copy, by parameter:
        (E, R, S, S, A) float64 values and (E, R, S, S) int64 visits, S = max_count + 1; and
        its pre-drawn uniforms, A per robot per step (`museum_mj.sim.limits.DRAWN_BYTES`)."""
        size = scenario.learning.max_count + 1
        actions = len(scenario.learning.actions)
        cells = n_episodes * scenario.n_robots * size * size
        drawn = DRAWN_BYTES * n_episodes * scenario.n_robots * actions
        return {"learning.max_count": cells * (16 * actions + 8), "learning.actions": drawn}

    @property
    def weights(self) -> np.ndarray:
        return self.actions[self.action]

    def observe(self, readings: Readings) -> np.ndarray:
        """(E, R, 2) state: (robots sensed, targets sensed), clipped."""
        return learner_state(readings, self.p.max_count)

    def rewards(self, readings: Readings, state: np.ndarray) -> dict[str, np.ndarray]:
        """The reward terms of the step just taken, (E, R) each; they sum to the reward."""
        return reward_terms(readings, state, self.state, self.p)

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
        self._trace.record(state, self.action, q)
        return self.weights

    def preferred_weights(self) -> np.ndarray:
        """(E, R, S, S) the weight each robot prefers in each state (`preferred_weights`)."""
        return preferred_weights(self.state_action_value, self.visits, self.actions)

    def report(self) -> list[dict[str, Any]]:
        """Per episode: each robot's preferred weight in every visited state
        (`learned_weights`), robot 0's minus robot 1's in state (1, 1)
        (`weight_difference_11`, None unless both decided) and whether they are equal
        (`draw_11`), the learning curve in state (1, 1) (`trace_11`, see `LearningTrace`) and
        the final `state_action_values` (R, S, S, A) array."""
        preferred = self.preferred_weights()
        return [
            {
                **learned_weights(preferred[e]),
                "trace_11": self._trace.episode(e),
                "state_action_values": self.state_action_value[e].copy(),
            }
            for e in range(preferred.shape[0])
        ]


class LearningTrace:
    """A compact learning curve for state (1, 1), the paper's state of interest.

    Over windows of `WINDOW` control steps: how many robot-steps each action (weight) was in
    force in state (1, 1), and at each window's end the mean over robots of the values of
    (1, 1)'s actions. 20000 steps give 20 points per curve, small enough for every row.
    """

    WINDOW = 1000  # control steps (32 s)

    def __init__(self, n_episodes: int, n_actions: int):
        self.steps = 0
        self._counts = np.zeros((n_episodes, n_actions), dtype=np.int64)
        self._actions = np.arange(n_actions)
        self.counts: list[np.ndarray] = []  # per window, (E, A)
        self.values: list[np.ndarray] = []  # per window end, (E, A)

    def record(self, state: np.ndarray, action: np.ndarray, values: np.ndarray) -> None:
        """One step: (E, R, 2) states, (E, R) actions in force, (E, R, S, S, A) values."""
        in_11 = (state[..., 0] == 1) & (state[..., 1] == 1)  # (E, R)
        chosen = in_11[..., None] & (action[..., None] == self._actions)  # (E, R, A)
        self._counts += chosen.sum(axis=1)
        self.steps += 1
        if self.steps % self.WINDOW == 0:
            self.counts.append(self._counts.copy())
            self.values.append(values[:, :, 1, 1].mean(axis=1))
            self._counts[:] = 0

    def episode(self, e: int) -> dict[str, Any]:
        """JSON: window length [steps], per-window action counts and mean (1, 1) values."""
        return self.as_json([c[e] for c in self.counts], [w[e] for w in self.values])

    @classmethod
    def as_json(cls, counts: Sequence[np.ndarray], values: Sequence[np.ndarray]) -> dict[str, Any]:
        """One episode's trace from its per-window (A,) action counts and mean (1, 1) values,
        as `episode` gives it (the compiled engine's windows come here too)."""
        return {
            "window_steps": cls.WINDOW,
            "action_counts": [c.tolist() for c in counts],
            "values": [[round(float(v), 4) for v in w] for w in values],
        }


def preferred_weights(values: np.ndarray, visits: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """(..., S, S) the weight preferred in each state from (..., S, S, A) state-action values
    and (..., S, S) visits: the action of the highest value, no noise; NaN for states never
    visited or whose highest value is shared by several actions."""
    best = actions[values.argmax(axis=-1)]
    unique = (values == values.max(axis=-1, keepdims=True)).sum(axis=-1) == 1
    return np.where((visits > 0) & unique, best, np.nan)


def learned_weights(preferred: np.ndarray) -> dict[str, Any]:
    """The JSON summary of one episode's (R, S, S) preferred weights (see `report`)."""
    learned = []
    for r in range(preferred.shape[0]):
        visited = np.argwhere(~np.isnan(preferred[r]))
        learned.append({f"({a}, {b})": float(preferred[r, a, b]) for a, b in visited})
    diff = None
    if preferred.shape[0] >= 2 and not np.isnan(preferred[:2, 1, 1]).any():
        diff = float(preferred[0, 1, 1] - preferred[1, 1, 1])
    return {
        "learned_weights": learned,
        "weight_difference_11": diff,
        "draw_11": None if diff is None else diff == 0.0,
    }
