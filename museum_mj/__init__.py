"""museum_mj: the museum problem (multi-robot tracking of moving targets) in MuJoCo.

from museum_mj import Scenario, make_backend
sim = make_backend(Scenario.preset("1t2r"), backend="mujoco", seed=0)
"""

from museum_mj.backends import BACKENDS, SimulationDiverged, make_backend, make_batch
from museum_mj.scenario import ConfigError, RobotSpec, Scenario

__all__ = [
    "BACKENDS",
    "ConfigError",
    "RobotSpec",
    "Scenario",
    "SimulationDiverged",
    "make_backend",
    "make_batch",
]
__version__ = "0.1.0"
