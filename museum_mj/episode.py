"""The loop: sense -> decide -> act -> step -> measure, for one episode or a batch.

`run_episodes` steps E episodes of one scenario together (one backend batch, one controller,
one metrics accumulator, all (E, ...) arrays); `run_episode` is the batch of one. Both give
bit-identical results for the same seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from museum_mj.control import Controller
from museum_mj.control.weighting import policy_reports
from museum_mj.metric_table import check_compiled
from museum_mj.metrics import EpisodeMetrics
from museum_mj.outcome import (
    ENGINES,
    RESERVED,
    EpisodeResult,
    StepView,
    check_report_keys,
    episode_result,
)
from museum_mj.sim.backends import BatchBackend, make_batch
from museum_mj.sim.limits import check_steps
from museum_mj.sim.scenario import ConfigError, Scenario

__all__ = [
    "ENGINES", "RESERVED", "EpisodeResult", "StepView", "check_report_keys", "episode_result",
    "resolve_engine", "run_episode", "run_episodes",
]  # fmt: skip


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
    steps = check_steps(scenario.steps if steps is None else steps)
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


def resolve_engine(mode: str, engine: str | None = None) -> str:
    """The engine that runs `mode`: `engine` if given, else "compiled" for the paper's modes
    (`museum_mj.control.MODES`) and "reference" for a plug-in policy ("pkg.mod:Class").

    The compiled engine also needs a kernel accumulator for every metric in force
    (`museum_mj.metric_table.check_compiled`): while a metric without one is registered,
    "compiled", asked for or the default, is refused, naming the metric and
    `--engine reference`, before anything runs.

    Raises:
        ConfigError: an unknown engine, "compiled" asked for a plug-in policy, or a metric
            the compiled engine cannot accumulate.
    """
    from museum_mj.control import MODES

    if engine is None:
        engine = "compiled" if mode in MODES else "reference"
        if engine == "compiled":
            check_compiled()
        return engine
    if engine not in ENGINES:
        raise ConfigError(f"engine: must be one of {list(ENGINES)}, got {engine!r}")
    if engine == "compiled" and mode not in MODES:
        raise ConfigError(
            f"engine: the compiled engine runs only the built-in modes {list(MODES)}; "
            f"plug-in policy {mode!r} runs on --engine reference"
        )
    if engine == "compiled":
        check_compiled()
    return engine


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
