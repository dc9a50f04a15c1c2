"""NumPy in, NumPy out: the engine's weight policies on whole batches, for the tests.

Each class keeps its policy's state in Warp arrays on the CPU and mirrors the reference's
interface (`update(readings) -> (E, R) weights` and the attributes the tests compare); each
`update` copies the readings in and launches one thread per episode. The engine's step will
keep the readings in Warp arrays too and copy nothing.
"""

from __future__ import annotations

import numpy as np

from museum_mj.control.learner import LearningTrace
from museum_mj.engine import policy_kernels as kernels
from museum_mj.engine._warp import wp
from museum_mj.engine.arrays import DEVICE
from museum_mj.engine.learner import learner_rule
from museum_mj.engine.policies import all_adjust_rule
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.sensing import Readings

TERMS = ("track_target", "near_robot", "state_change")


def _in(a: np.ndarray, dtype: type = wp.float64) -> wp.array:
    return wp.array(np.ascontiguousarray(a), dtype=dtype, device=DEVICE)


def _readings_in(readings: Readings, with_targets: bool = True) -> list[wp.array]:
    seen = [_in(readings.target_seen, wp.bool)]
    robots = [_in(readings.robot_xy), _in(readings.robot_seen, wp.bool)]
    return [_in(readings.target_xy), *seen, *robots] if with_targets else [*seen, *robots]


class FixedWeightArrays:
    """Pure APF (`control.weighting.FixedWeight`): weights (E, R) all 1.0."""

    def __init__(self, scenario: Scenario, n_episodes: int):
        self._weights = wp.zeros((n_episodes, scenario.n_robots), dtype=wp.float64, device=DEVICE)

    def update(self, readings: Readings) -> np.ndarray:
        wp.launch(kernels.fixed_weight_kernel, dim=self._weights.shape[0],
                  inputs=[1.0, self._weights], device=DEVICE)  # fmt: skip
        return self._weights.numpy()


class AllAdjustArrays:
    """All-adjust (`control.all_adjust.AllAdjust`) with the scenario's rule, scope and
    recovery: `update` returns the (E, R) weights; `target_weights` is (E, R, M) with scope
    "target", None with scope "robot", as the reference's attributes."""

    def __init__(self, scenario: Scenario, n_episodes: int):
        self._rule = all_adjust_rule(scenario.all_adjust)
        shape = (n_episodes, scenario.n_robots, scenario.n_targets)
        self._was_crowded = wp.zeros(shape, dtype=wp.bool, device=DEVICE)
        self._target_weights = _in(np.ones(shape))
        self._weights = _in(np.ones(shape[:2]))

    def update(self, readings: Readings) -> np.ndarray:
        inputs = [*_readings_in(readings), self._rule, self._was_crowded, self._target_weights,
                  self._weights]  # fmt: skip
        wp.launch(kernels.all_adjust_kernel, dim=self._weights.shape[0], inputs=inputs,
                  device=DEVICE)  # fmt: skip
        return self._weights.numpy()

    @property
    def target_weights(self) -> np.ndarray | None:
        return self._target_weights.numpy() if self._rule.per_target else None


class LearnerArrays:
    """The concurrent learner (`control.learner.ConcurrentLearner`) on pre-drawn uniforms.

    Args:
        uniforms: (E, T, R, A) in [0, 1), the exploration draws of T steps (the reference's
            `BlockNoise` (E, R, A) per step); step t of `update` uses uniforms[:, t].
        window: steps of a `LearningTrace` window.
    Attributes mirror the reference's: `state_action_value` (E, R, S, S, A), `visits`
    (E, R, S, S), `action` (E, R), `state` (E, R, 2), `unchanged` (E, R), `last_reward`
    (the terms of the step just taken, {} after the first), and the trace's `counts` and
    `values`, one (E, A) array per finished window.
    """

    def __init__(
        self,
        scenario: Scenario,
        n_episodes: int,
        uniforms: np.ndarray,
        window: int = LearningTrace.WINDOW,
    ):
        p = scenario.learning
        self._rule = learner_rule(p, window)
        self.size = p.max_count + 1
        n_robots, n_actions = scenario.n_robots, len(p.actions)
        if uniforms.shape[0] != n_episodes or uniforms.shape[2:] != (n_robots, n_actions):
            raise ValueError(
                f"uniforms: expected shape ({n_episodes}, T, {n_robots}, {n_actions}), "
                f"got {uniforms.shape}"
            )
        self._t = 0
        cells = (n_episodes, n_robots, self.size * self.size)
        windows = uniforms.shape[1] // window
        z = {"device": DEVICE}
        self._arrays = {
            "actions": _in(np.asarray(p.actions, dtype=float)),
            "u": _in(uniforms),
            "q": _in(np.full((*cells, n_actions), float(p.initial_value))),
            "visits": wp.zeros(cells, dtype=wp.int64, **z),
            "action": wp.zeros(cells[:2], dtype=wp.int32, **z),
            "state": wp.zeros((*cells[:2], 2), dtype=wp.int32, **z),
            "unchanged": wp.zeros(cells[:2], dtype=wp.int32, **z),
            "steps": wp.zeros(n_episodes, dtype=wp.int32, **z),
            "terms": wp.zeros((*cells[:2], 3), dtype=wp.float64, **z),
            "weights": wp.zeros(cells[:2], dtype=wp.float64, **z),
            "counts": wp.zeros((n_episodes, n_actions), dtype=wp.int64, **z),
            "window_counts": wp.zeros((n_episodes, windows, n_actions), dtype=wp.int64, **z),
            "window_values": wp.zeros((n_episodes, windows, n_actions), dtype=wp.float64, **z),
        }
        self.last_reward: dict[str, np.ndarray] = {}

    def update(self, readings: Readings) -> np.ndarray:
        """One step of learning and selection; returns the (E, R) weights to use."""
        if self._t == self._arrays["u"].shape[1]:
            raise ValueError(f"uniforms: all {self._t} steps' draws are used")
        inputs = [self._t, *_readings_in(readings, with_targets=False), self._rule,
                  *self._arrays.values()]  # fmt: skip
        wp.launch(kernels.learner_kernel, dim=self._arrays["steps"].shape[0], inputs=inputs,
                  device=DEVICE)  # fmt: skip
        if self._t > 0:
            terms = self._arrays["terms"].numpy()
            self.last_reward = {name: terms[..., i] for i, name in enumerate(TERMS)}
        self._t += 1
        return self._arrays["weights"].numpy()

    def _get(self, name: str) -> np.ndarray:
        return self._arrays[name].numpy()

    @property
    def state_action_value(self) -> np.ndarray:
        q = self._get("q")
        return q.reshape(*q.shape[:2], self.size, self.size, q.shape[-1])

    @property
    def visits(self) -> np.ndarray:
        v = self._get("visits")
        return v.reshape(*v.shape[:2], self.size, self.size)

    @property
    def action(self) -> np.ndarray:
        return self._get("action")

    @property
    def state(self) -> np.ndarray:
        return self._get("state")

    @property
    def unchanged(self) -> np.ndarray:
        return self._get("unchanged")

    @property
    def counts(self) -> list[np.ndarray]:
        done = self._t // self._rule.window
        return list(self._get("window_counts")[:, :done].transpose(1, 0, 2))

    @property
    def values(self) -> list[np.ndarray]:
        done = self._t // self._rule.window
        return list(self._get("window_values")[:, :done].transpose(1, 0, 2))
