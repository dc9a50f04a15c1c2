"""Backends by name: {"mujoco": real physics, "kinematic": the ideal unicycle twin}."""

from __future__ import annotations

from collections.abc import Sequence

from museum_mj.sim.backends.base import BatchBackend, Sim
from museum_mj.sim.backends.kinematic import KinematicBackend
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.errors import SimulationDiverged
from museum_mj.sim.scenario import ConfigError, Scenario

BACKENDS: dict[str, type[BatchBackend]] = {"mujoco": MujocoBackend, "kinematic": KinematicBackend}


def make_batch(
    scenario: Scenario, backend: str = "mujoco", seeds: int | Sequence[int] = 0
) -> BatchBackend:
    """A batch of episodes, one per seed, stepped together."""
    if backend not in BACKENDS:
        raise ConfigError(f"backend: unknown backend {backend!r}; choose from {sorted(BACKENDS)}")
    return BACKENDS[backend](scenario, seeds)


def make_backend(scenario: Scenario, backend: str = "mujoco", seed: int = 0) -> Sim:
    """One episode of `scenario` on the named backend, reset from `seed`."""
    return Sim(make_batch(scenario, backend, [seed]))


__all__ = [
    "BACKENDS",
    "BatchBackend",
    "Sim",
    "SimulationDiverged",
    "make_backend",
    "make_batch",
]
