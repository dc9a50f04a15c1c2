"""The configuration error every layer raises (re-exported by `museum_mj.sim.scenario`)."""

from __future__ import annotations


class ConfigError(ValueError):
    """An invalid or unknown configuration value; the message names the field."""
