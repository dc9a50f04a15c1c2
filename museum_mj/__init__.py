"""museum_mj: the museum problem (multi-robot tracking of moving targets) in MuJoCo.

    from museum_mj import Scenario, make_backend
    sim = make_backend(Scenario.preset("1t2r"), backend="mujoco", seed=0)

The package is laid out in rooms: `sim` (scenario, world, backends, sensing, differential
drive), `control` (APF, drive law, weight policies), `metrics` and `episode` (the loop),
`viz` (rendering and video) and `lab` (sweeps, store, reports, fidelity, benchmarks). The names
below are loaded on first use, so `import museum_mj.control` needs neither mujoco nor
dm_control.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.2.0"

_LAZY = {
    "BACKENDS": "museum_mj.sim.backend_table",
    "SimulationDiverged": "museum_mj.sim.errors",
    "make_backend": "museum_mj.sim.backends",
    "make_batch": "museum_mj.sim.backends",
    "ConfigError": "museum_mj.sim.scenario",
    "RobotSpec": "museum_mj.sim.scenario",
    "Scenario": "museum_mj.sim.scenario",
}
__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'museum_mj' has no attribute {name!r}")
