"""Backends by name, from the table `museum_mj.sim.backend_table`: "mujoco" (real physics) and
"kinematic" (the ideal unicycle twin), and any backend registered there. A backend's module
is imported when its first batch is built."""

from __future__ import annotations

from collections.abc import Sequence

from museum_mj.sim import backend_table
from museum_mj.sim.backend_table import BACKENDS, Capabilities
from museum_mj.sim.backends.base import BatchBackend, Sim
from museum_mj.sim.errors import SimulationDiverged
from museum_mj.sim.scenario import Scenario


def backend_class(backend: str) -> type[BatchBackend]:
    """The class of the registered backend `backend` (ConfigError for an unknown name)."""
    cls = backend_table.load(backend)
    if not issubclass(cls, BatchBackend):
        raise TypeError(f"backend {backend!r}: {cls.__qualname__} is not a BatchBackend")
    return cls


def make_batch(
    scenario: Scenario,
    backend: str = "mujoco",
    seeds: int | Sequence[int] = 0,
    nthread: int | None = None,
) -> BatchBackend:
    """A batch of episodes, one per seed, stepped together.

    nthread: threads of a backend whose `capabilities.threads` is "pool" (default: its own,
    one per core); ignored by the others, which step on one thread.
    """
    cls = backend_class(backend)
    if nthread is not None and cls.capabilities.threads == "pool":
        return cls(scenario, seeds, nthread=nthread)  # type: ignore[call-arg]
    return cls(scenario, seeds)


def make_backend(scenario: Scenario, backend: str = "mujoco", seed: int = 0) -> Sim:
    """One episode of `scenario` on the named backend, reset from `seed`."""
    return Sim(make_batch(scenario, backend, [seed]))


__all__ = [
    "BACKENDS",
    "BatchBackend",
    "Capabilities",
    "Sim",
    "SimulationDiverged",
    "backend_class",
    "make_backend",
    "make_batch",
]
