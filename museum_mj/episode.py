"""The loop: sense -> decide -> act -> step -> measure, for one episode or a batch.

`run_episodes` steps E episodes of one scenario together (one backend batch, one controller,
one metrics accumulator, all (E, ...) arrays); `run_episode` is the batch of one. Both give
bit-identical results for the same seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from museum_mj.control import Controller
from museum_mj.control.weighting import ConcurrentLearner
from museum_mj.metrics import EpisodeMetrics
from museum_mj.sim.backends import BatchBackend, make_batch
from museum_mj.sim.scenario import ConfigError, Scenario


@dataclass(frozen=True)
class StepView:
    """What an observer (a video, a progress bar) sees after each control step of a batch."""

    step: int
    time: float  # s
    robot_poses: np.ndarray  # (E, R, 3)
    target_positions: np.ndarray  # (E, M, 2)
    weights: np.ndarray  # (E, R) attraction weights in force
    observers: np.ndarray  # (E, M) robots observing each target
    wheel_speeds: np.ndarray  # (E, R, 2) rad/s commanded during the step (saturated)


@dataclass
class EpisodeResult:
    """One episode's outcome; JSON-ready through `summary()`.

    learned_weights: per robot, {"(robots, targets)": preferred weight} for every visited state
    (learning mode; None otherwise). weight_difference_11: robot 0's minus robot 1's preferred
    weight in state (1, 1), None if either never visited it; draw_11: whether they are equal.
    """

    mode: str
    backend: str
    scenario: str
    group: str
    seed: int
    steps: int
    control_dt: float
    waste_steps: int
    waste_time_s: float
    mean_targets_observed: float
    targets_observed_fraction: float
    mean_free_robots: float
    learned_weights: list[dict[str, float]] | None = None
    weight_difference_11: float | None = None
    draw_11: bool | None = None
    video: str | None = None
    weight_trace: np.ndarray | None = field(default=None, repr=False)  # (steps, R)
    state_action_values: np.ndarray | None = field(default=None, repr=False)  # (R, S, S, A)

    def summary(self) -> dict[str, Any]:
        """Everything but the arrays, as plain JSON types."""
        out = asdict(self)
        out.pop("weight_trace")
        out.pop("state_action_values")
        return out


def _learned(preferred: np.ndarray) -> tuple[list[dict[str, float]], float | None, bool | None]:
    """Per-robot tables of preferred weights and the (1, 1) difference, from (R, S, S)."""
    learned = []
    for r in range(preferred.shape[0]):
        visited = np.argwhere(~np.isnan(preferred[r]))
        learned.append({f"({a}, {b})": float(preferred[r, a, b]) for a, b in visited})
    if preferred.shape[0] < 2 or np.isnan(preferred[:2, 1, 1]).any():
        return learned, None, None
    diff = float(preferred[0, 1, 1] - preferred[1, 1, 1])
    return learned, diff, diff == 0.0


def run_episodes(
    scenario: Scenario,
    mode: str,
    backend: str | BatchBackend,
    seeds: Sequence[int],
    steps: int | None = None,
    record_trace: bool = False,
    on_step: Callable[[StepView], None] | None = None,
) -> list[EpisodeResult]:
    """Run len(seeds) episodes together; returns one result per seed, in order.

    Args:
        backend: a backend name ('mujoco', 'kinematic') or a batch built for these seeds.
        steps: control steps (default: scenario.steps, the paper's 20000).
        record_trace: keep each robot's weight at every step.
        on_step: called after each step with a `StepView` (for videos and progress bars).
    """
    steps = scenario.steps if steps is None else steps
    if not isinstance(steps, int) or steps < 1:
        raise ConfigError(f"steps: must be a positive integer, got {steps!r}")
    sim = make_batch(scenario, backend, list(seeds)) if isinstance(backend, str) else backend
    if isinstance(backend, BatchBackend):
        sim.reset(list(seeds))
    controller = Controller(mode, scenario, sim.streams)
    metrics = EpisodeMetrics(
        sim.n_episodes, scenario.n_robots, scenario.n_targets, scenario.control_dt
    )
    trace = (
        np.empty((steps, sim.n_episodes, scenario.n_robots), np.float32) if record_trace else None
    )
    readings = sim.sense()
    for k in range(steps):
        sim.set_wheel_speeds(controller.act(readings))
        if trace is not None:
            trace[k] = controller.weights
        sim.step()
        readings = sim.sense()
        observers = metrics.record(readings)
        if on_step is not None:
            on_step(
                StepView(
                    k,
                    sim.time,
                    sim.robot_poses(),
                    sim.target_positions(),
                    controller.weights,
                    observers,
                    sim.wheel_speeds,
                )
            )
    policy = controller.policy
    preferred = policy.preferred_weights() if isinstance(policy, ConcurrentLearner) else None
    return [
        _result(scenario, mode, sim, policy, preferred, metrics, trace, e, steps)
        for e in range(sim.n_episodes)
    ]


def _result(
    sc: Scenario,
    mode: str,
    sim: BatchBackend,
    policy: object,
    preferred: np.ndarray | None,
    metrics: EpisodeMetrics,
    trace: np.ndarray | None,
    e: int,
    steps: int,
) -> EpisodeResult:
    learned = diff = draw = values = None
    if isinstance(policy, ConcurrentLearner) and preferred is not None:
        learned, diff, draw = _learned(preferred[e])
        values = policy.state_action_value[e].copy()
    result = EpisodeResult(
        mode=mode,
        backend=sim.name,
        scenario=sc.name,
        group=sc.group,
        seed=int(sim.seeds[e]),
        steps=steps,
        control_dt=sc.control_dt,
        waste_steps=int(metrics.waste_steps[e]),
        waste_time_s=float(metrics.waste_time_s[e]),
        mean_targets_observed=float(metrics.mean_targets_observed[e]),
        targets_observed_fraction=float(metrics.targets_observed_fraction[e]),
        mean_free_robots=float(metrics.mean_free_robots[e]),
        learned_weights=learned,
        weight_difference_11=diff,
        draw_11=draw,
        weight_trace=None if trace is None else trace[:, e].copy(),
        state_action_values=values,
    )
    assert all(math.isfinite(v) for v in (result.waste_time_s, result.mean_free_robots))
    return result


def run_episode(
    scenario: Scenario,
    mode: str = "learning",
    backend: str = "mujoco",
    seed: int = 0,
    steps: int | None = None,
    record_trace: bool = True,
    on_step: Callable[[StepView], None] | None = None,
) -> EpisodeResult:
    """One episode; see `run_episodes`."""
    return run_episodes(scenario, mode, backend, [seed], steps, record_trace, on_step)[0]
