"""The errors every layer raises, in a module that imports nothing, so that code which only
reports them (`museum_mj.lab.cli`) needs no physics: `ConfigError` (re-exported by
`museum_mj.sim.scenario`) and `SimulationDiverged` (re-exported by `museum_mj.sim.backends`)."""

from __future__ import annotations


class ConfigError(ValueError):
    """An invalid or unknown configuration value; the message names the field."""


class SimulationDiverged(RuntimeError):
    """An episode's physics is no longer a result: MuJoCo flagged a warning (bad
    accelerations, full contact buffer, ...), the state became non-finite, or MuJoCo reset
    the simulation. The message names the episode, its seed and the control step."""
