"""The loop: sense -> decide -> act -> step -> measure, for one episode or a batch.

`run_episodes` steps E episodes of one scenario together (one backend batch, one controller,
one metrics accumulator, all (E, ...) arrays); `run_episode` is the batch of one. Both give
bit-identical results for the same seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from museum_mj.control import Controller
from museum_mj.control.policy_values import PolicyError, checked_report
from museum_mj.control.weighting import policy_reports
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

    policy_report: what the weight policy reports for the episode (its optional `report()`),
    JSON values only; `summary()` merges them into the row. The learner reports
    `learned_weights` (per robot, {"(robots, targets)": preferred weight} for every visited
    state), `weight_difference_11` (robot 0's minus robot 1's preferred weight in state (1, 1),
    None if either never decided it) and `draw_11` (whether they are equal).
    arrays: the policy's array results (the learner's final `state_action_values`,
    (R, S, S, A)); `weight_trace`: (steps, R) weights in force, when recorded.
    mean_free_robots: time-mean number of robots with no target in range (the paper's "free
    (no need for tracking)"); mean_unneeded_robots: time-mean number of robots outside a
    smallest set that observes every observed target (see `museum_mj.metrics`).
    """

    mode: str
    backend: str
    engine: str  # "compiled" or "reference" (`ENGINES`): what ran the controllers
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
    mean_unneeded_robots: float
    policy_report: dict[str, Any] = field(default_factory=dict)
    video: str | None = None
    weight_trace: np.ndarray | None = field(default=None, repr=False)  # (steps, R)
    arrays: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def summary(self) -> dict[str, Any]:
        """Everything but the arrays, as plain JSON types; the policy's report merged in."""
        out = {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name not in ("weight_trace", "arrays", "policy_report")
        }
        return {**out, **self.policy_report}


def run_episodes(
    scenario: Scenario,
    mode: str,
    backend: str | BatchBackend,
    seeds: Sequence[int],
    steps: int | None = None,
    record_trace: bool = False,
    on_step: Callable[[StepView], None] | None = None,
    engine: str | None = None,
) -> list[EpisodeResult]:
    """Run len(seeds) episodes together; returns one result per seed, in order.

    Args:
        backend: a backend name ('mujoco', 'kinematic') or a batch built for these seeds.
        steps: control steps (default: scenario.steps, the paper's 20000).
        record_trace: keep each robot's weight at every step.
        on_step: called after each step with a `StepView` (for videos and progress bars).
        engine: what runs the controllers (`resolve_engine`): "compiled" (`museum_mj.engine`,
            the default for the paper's modes) or "reference" (the NumPy controllers, the
            only engine of plug-in policies). Both give the same numbers for the same seeds.
    """
    steps = scenario.steps if steps is None else steps
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ConfigError(f"steps: must be a positive integer, got {steps!r}")
    if resolve_engine(mode, engine) == "compiled":
        from museum_mj.engine.episodes import run_compiled_episodes

        return run_compiled_episodes(
            scenario, mode, backend, seeds, steps, record_trace, on_step
        )  # fmt: skip
    sim = make_batch(scenario, backend, list(seeds)) if isinstance(backend, str) else backend
    if isinstance(backend, BatchBackend):
        sim.reset(list(seeds))
    controller = Controller(mode, scenario, sim.streams, sim.seeds)
    check_report_keys(controller.policy, mode, sim.n_episodes)  # refused before any step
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
    reports = policy_reports(controller.policy, sim.n_episodes, mode)
    return [
        episode_result(
            scenario, mode, sim.name, "reference", sim.seeds, reports[e], metrics, trace, e, steps
        )
        for e in range(sim.n_episodes)
    ]


ENGINES = ("compiled", "reference")


def resolve_engine(mode: str, engine: str | None = None) -> str:
    """The engine that runs `mode`: `engine` if given, else "compiled" for the paper's modes
    (`museum_mj.control.MODES`) and "reference" for a plug-in policy ("pkg.mod:Class").

    Raises:
        ConfigError: an unknown engine, or "compiled" asked for a plug-in policy.
    """
    from museum_mj.control import MODES

    if engine is None:
        return "compiled" if mode in MODES else "reference"
    if engine not in ENGINES:
        raise ConfigError(f"engine: must be one of {list(ENGINES)}, got {engine!r}")
    if engine == "compiled" and mode not in MODES:
        raise ConfigError(
            f"engine: the compiled engine runs only the built-in modes {list(MODES)}; "
            f"plug-in policy {mode!r} runs on --engine reference"
        )
    return engine


RESERVED = {
    *(f.name for f in fields(EpisodeResult)),
    *("grid", "variant", "fingerprint", "version"),  # the sweep's row keys
}


def check_report_keys(policy: object, mode: str, n_episodes: int) -> None:
    """ConfigError if the policy's `report()` would overwrite a row key (RESERVED).

    Called before the first step, so a clash is refused before anything is simulated; a
    report that cannot be made before any step is checked after the episode instead.
    """
    try:
        reports = policy_reports(policy, n_episodes, mode)
    except PolicyError:
        return
    for report in reports:
        _refuse_reserved(report, mode)


def _refuse_reserved(report: dict[str, Any], mode: str) -> None:
    clash = RESERVED & set(report)
    if clash:  # a policy's report must not overwrite what identifies the row
        raise ConfigError(f"mode: {mode}.report() uses reserved keys {sorted(clash)}")


def episode_result(
    sc: Scenario,
    mode: str,
    backend: str,
    engine: str,
    seeds: Sequence[int],
    report: dict[str, Any],
    metrics: EpisodeMetrics,
    trace: np.ndarray | None,
    e: int,
    steps: int,
) -> EpisodeResult:
    """The result of episode `e` of a batch run on `backend` (its name) by `engine` with these
    `seeds`, from the metric sums, the policy's report for it and the (steps, E, R) weight
    trace; every engine builds its results here."""
    _refuse_reserved(report, mode)
    checked_report(report, mode, int(seeds[e]))
    arrays = {k: v for k, v in report.items() if isinstance(v, np.ndarray)}
    values = {k: v for k, v in report.items() if k not in arrays}
    result = EpisodeResult(
        mode=mode,
        backend=backend,
        engine=engine,
        scenario=sc.name,
        group=sc.group,
        seed=int(seeds[e]),
        steps=steps,
        control_dt=sc.control_dt,
        waste_steps=int(metrics.waste_steps[e]),
        waste_time_s=float(metrics.waste_time_s[e]),
        mean_targets_observed=float(metrics.mean_targets_observed[e]),
        targets_observed_fraction=float(metrics.targets_observed_fraction[e]),
        mean_free_robots=float(metrics.mean_free_robots[e]),
        mean_unneeded_robots=float(metrics.mean_unneeded_robots[e]),
        policy_report=values,
        weight_trace=None if trace is None else trace[:, e].copy(),
        arrays=arrays,
    )
    assert all(
        math.isfinite(v)
        for v in (result.waste_time_s, result.mean_free_robots, result.mean_unneeded_robots)
    )
    return result


def run_episode(
    scenario: Scenario,
    mode: str = "learning",
    backend: str = "mujoco",
    seed: int = 0,
    steps: int | None = None,
    record_trace: bool = True,
    on_step: Callable[[StepView], None] | None = None,
    engine: str | None = None,
) -> EpisodeResult:
    """One episode; see `run_episodes`."""
    return run_episodes(scenario, mode, backend, [seed], steps, record_trace, on_step, engine)[0]
