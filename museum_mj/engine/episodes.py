"""`museum_mj.episode.run_episodes` on the compiled engine: the entry point of `engine`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from museum_mj.episode import EpisodeResult, StepView
from museum_mj.sim.scenario import Scenario


def run_compiled_episodes(
    scenario: Scenario,
    mode: str,
    backend: Any,
    seeds: Sequence[int],
    steps: int,
    record_trace: bool = False,
    on_step: Callable[[StepView], None] | None = None,
) -> list[EpisodeResult]:
    """`run_episodes(..., engine="compiled")`."""
    from museum_mj.engine.twin_episodes import run_twin_episodes

    if backend != "kinematic" or record_trace or on_step is not None:
        raise NotImplementedError("compiled engine: only the kinematic twin without hooks yet")
    return run_twin_episodes(scenario, mode, seeds, steps)
