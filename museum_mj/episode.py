"""Whole episodes: sense -> decide -> act -> step -> measure, for one episode or a batch.

`run_episodes` steps E episodes of one scenario together (one backend batch, one controller,
one metrics accumulator, all (E, ...) arrays): on the compiled engine through
`museum_mj.engine.episodes`, on the reference engine through `museum_mj.loop.EpisodeLoop`,
the loop the PettingZoo env steps too. `run_episode` is the batch of one. Both give
bit-identical results for the same seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from museum_mj.loop import EpisodeLoop
from museum_mj.metric_table import check_compiled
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
    threads: int | None = None,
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
        threads: host threads the compiled engine runs its kernels on: the twin's lanes
            (`museum_mj.sim.lanes`, contiguous shares of the episodes taken as they fall
            behind), or one share each for launches made every step (default
            `museum_mj.engine.shares.kernel_threads`: one per core this process may use).
            The results do not depend on it; the reference engine ignores it, and a
            backend's physics keeps its own threads (MuJoCo's lanes run on those).
    """
    steps = check_steps(scenario.steps if steps is None else steps)
    if resolve_engine(mode, engine) == "compiled":
        from museum_mj.engine.episodes import run_compiled_episodes

        return run_compiled_episodes(
            scenario, mode, backend, seeds, steps, record_trace, on_step, threads
        )  # fmt: skip
    sim = make_batch(scenario, backend, list(seeds)) if isinstance(backend, str) else backend
    loop = EpisodeLoop(scenario, mode, sim, steps if record_trace else None)
    loop.reset(list(seeds))
    for _ in range(steps):
        loop.step()
        if on_step is not None:
            on_step(loop.view())
    return loop.results()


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
