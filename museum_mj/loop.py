"""The episode loop of the reference engine: reset -> step ... -> results.

An `EpisodeLoop` holds one batch backend, the controller of one mode, the metrics accumulator
and the latest readings. Each `step()` is sense -> decide -> act -> step -> measure for every
episode of the batch:

    loop = EpisodeLoop(scenario, "learning", make_batch(scenario, "kinematic", seeds))
    loop.reset(seeds)
    for _ in range(scenario.steps):
        loop.step()
    results = loop.results()

It is the one loop behind everything that steps the reference controllers:
`museum_mj.episode.run_episodes` (and through it the sweep's tasks, fidelity and the bench)
runs it to the end, and `museum_mj.env.MuseumParallelEnv` takes one `step()` per env step,
with the weights its agents chose (a `ChosenWeights` policy) or with their wheel speeds
(`step(wheel_speeds)`, no controller). So the env cannot drift from the experiments.
The compiled engine (`museum_mj.engine.episodes`) runs the same steps in kernels.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from museum_mj.control import Controller
from museum_mj.control.weighting import policy_reports
from museum_mj.metrics import EpisodeMetrics
from museum_mj.outcome import EpisodeResult, StepView, check_report_keys, episode_result
from museum_mj.sim.backends import BatchBackend
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.sensing import Readings

ENGINE = "reference"  # what the loop's rows record as their engine


class EpisodeLoop:
    """E episodes of one scenario under one weight policy, one control step at a time.

    Args:
        scenario: the museum, its robots and its controllers' parameters.
        mode: the weight policy (a paper mode or "pkg.mod:Class"); None for a caller that
            drives the wheels itself (every `step` then needs `wheel_speeds`).
        sim: the batch backend; `reset` restarts it.
        trace_steps: keep each robot's weight in force at each of the first `trace_steps`
            control steps (for `EpisodeResult.weight_trace`); None keeps none.

    Attributes (after `reset`): `readings` (the latest `Readings`), `observers` ((E, M) robots
    observing each target), `metrics` (`EpisodeMetrics`), `controller` (None without a mode),
    `steps` (control steps taken).
    """

    def __init__(
        self,
        scenario: Scenario,
        mode: str | None,
        sim: BatchBackend,
        trace_steps: int | None = None,
    ) -> None:
        self.scenario, self.mode, self.sim = scenario, mode, sim
        self.trace_steps = trace_steps
        self.controller: Controller | None = None
        self.steps = 0

    def reset(
        self, seeds: Sequence[int] | None = None, robot_poses: np.ndarray | None = None
    ) -> Readings:
        """Start new episodes from `seeds` (default: the backend's current ones), at the
        backend's start poses or at `robot_poses` (E, R, 3: x [m], y [m], yaw [rad]); returns
        the first readings. A policy whose report would overwrite a row key is refused here,
        before any step (ConfigError)."""
        sc, sim = self.scenario, self.sim
        sim.reset(None if seeds is None else list(seeds), robot_poses)
        self.controller = None
        if self.mode is not None:
            self.controller = Controller(self.mode, sc, sim.streams, sim.seeds)
            check_report_keys(self.controller.policy, self.mode, sim.n_episodes)
        self.metrics = EpisodeMetrics(sim.n_episodes, sc.n_robots, sc.n_targets, sc.control_dt)
        self._trace = (
            None
            if self.trace_steps is None
            else np.empty((self.trace_steps, sim.n_episodes, sc.n_robots), np.float32)
        )
        self.readings = sim.sense()
        self.observers = self.readings.target_seen.sum(axis=1)
        self.steps = 0
        return self.readings

    def step(self, wheel_speeds: np.ndarray | None = None) -> Readings:
        """One control step of every episode: the controller's wheel speeds from the current
        readings, or the given (E, R, 2) `wheel_speeds`, rad/s (the backend saturates them);
        the backend steps, the robots sense, the metrics record. Returns the new readings."""
        if wheel_speeds is None:
            if self.controller is None:
                raise ValueError("step(): a loop without a mode needs wheel_speeds")
            wheel_speeds = self.controller.act(self.readings)
        self.sim.set_wheel_speeds(wheel_speeds)
        if self._trace is not None and self.steps < len(self._trace):
            self._trace[self.steps] = self.weights
        self.sim.step()
        self.readings = self.sim.sense()
        self.observers = self.metrics.record(self.readings)
        self.steps += 1
        return self.readings

    @property
    def weights(self) -> np.ndarray:
        """(E, R) attraction weights in force; 1.0 without a controller (the APF's)."""
        if self.controller is None:
            return np.ones((self.sim.n_episodes, self.scenario.n_robots))
        return self.controller.weights

    def view(self) -> StepView:
        """What an observer (a video, a progress bar) sees after the last step."""
        sim = self.sim
        return StepView(
            self.steps - 1,
            sim.time,
            sim.robot_poses(),
            sim.target_positions(),
            self.weights,
            self.observers,
            sim.wheel_speeds,
        )

    def results(self) -> list[EpisodeResult]:
        """One result per episode, in seed order, of the steps taken so far (a loop with a
        mode only: the result names its policy)."""
        if self.mode is None:
            raise ValueError("results(): a loop without a mode has no policy to report")
        sim = self.sim
        reports = policy_reports(self.controller.policy, sim.n_episodes, self.mode)
        trace = None if self._trace is None else self._trace[: self.steps]
        return [
            episode_result(
                self.scenario,
                self.mode,
                sim.name,
                ENGINE,
                sim.seeds,
                reports[e],
                self.metrics,
                trace,
                e,
                self.steps,
            )  # fmt: skip
            for e in range(sim.n_episodes)
        ]
