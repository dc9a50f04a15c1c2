"""One batch of a sweep, and the function that runs it, wherever it runs (this process, a
worker process or a Ray task): the same `Task` always gives the same rows."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from museum_mj import metric_table
from museum_mj.episode import resolve_engine
from museum_mj.lab.grid import Configuration
from museum_mj.sim import backend_table

# What a worker must be told of this process's run-time registrations: the backend table's
# and the metric table's snapshots (a spawned process or a Ray task knows only the package's).
Registrations = tuple[list[tuple[str, str, backend_table.Capabilities]], list[dict[str, Any]]]


def registrations() -> Registrations:
    """This process's user backends and metrics, for `adopt` in a worker."""
    return backend_table.snapshot(), metric_table.snapshot()


def adopt(found: Registrations | None) -> None:
    """Register in this worker every backend and metric of `registrations()` it lacks, so
    its rows are the rows this process would write."""
    if found is not None:
        backend_table.restore(found[0])
        metric_table.restore(found[1])


@dataclass(frozen=True)
class Task:
    """One batch: some seeds of one configuration under one mode on one backend and engine.

    engine: "compiled" or "reference"; None (the default) is resolved at once to the mode's
    default (`museum_mj.episode.resolve_engine`), so a task always names the engine its rows
    record. ConfigError for "compiled" with a plug-in policy.
    """

    configuration: Configuration
    mode: str
    backend: str
    seeds: tuple[int, ...]
    grid: str
    engine: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "engine", resolve_engine(self.mode, self.engine))


def run_task(task: Task, nthread: int | None = None) -> list[dict[str, Any]]:
    """Run one batch; returns its rows, in seed order.

    nthread: threads of a batch of a thread-pool backend (`Capabilities.threads` "pool";
    default: its own, one per core, at most one per episode), or the host threads the
    compiled engine runs the twin's episodes on (a "process" backend: the sweep's workers
    pass 1, being a process per core already; default one per core). The rows do not depend
    on it.
    """
    from museum_mj import __version__
    from museum_mj.episode import run_episodes

    c = task.configuration
    backend: Any = task.backend
    if nthread is not None and backend_table.capabilities(task.backend).threads == "pool":
        from museum_mj.sim.backends import make_batch

        backend = make_batch(c.scenario, task.backend, task.seeds, nthread=nthread)
    results = run_episodes(c.scenario, task.mode, backend, task.seeds, c.scenario.steps,
                           engine=task.engine, threads=nthread)  # fmt: skip
    meta = {
        "grid": task.grid,
        "variant": c.variant,
        "fingerprint": c.fingerprint,
        "version": __version__,
    }
    return [{**r.summary(), **meta} for r in results]
