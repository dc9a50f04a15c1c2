"""What `museum_mj.env.MuseumParallelEnv` checks and copies: its seeds and actions, each refused
in one line naming the agent, and the picklable snapshot of its simulator.

A snapshot is every attribute of the backend except what its constructor rebuilds (MuJoCo's
`Batch`, which cannot be pickled, the arrays bound to it, the compiled model), plus the
values of MuJoCo's state rows: the fields of `mjSTATE_INTEGRATION`, everything a
non-persistent batch carries from one call to the next (a count against `Batch.nstate` makes
sure none is missed). Restoring builds the backend anew and writes both back, so the copy
steps on bit for bit as the original.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from museum_mj.sim.backends import BatchBackend, make_batch
from museum_mj.sim.backends.mujoco_checks import STATE_FIELDS, warning_counts
from museum_mj.sim.scenario import ConfigError, Scenario

DEFAULT_MAX_CYCLES = 20000  # control steps: the paper's 640 s
# what MujocoBackend.__init__ builds from the scenario and binds to its batch
REBUILT = frozenset({"model", "index", "_batch", "_qpos", "_qvel", "_ctrl", "_mocap", "_time",
                     "_warnings", "_lanes"})  # fmt: skip


def episode_limit(max_steps: int | None, max_cycles: int | None) -> int:
    """The episode length, control steps, from either name (default DEFAULT_MAX_CYCLES);
    ConfigError (one line) for two different values or a non-positive integer."""
    if max_steps is not None and max_cycles is not None and max_steps != max_cycles:
        raise ConfigError(
            f"max_cycles: PettingZoo's name for max_steps; give one, got max_steps={max_steps!r}"
            f" and max_cycles={max_cycles!r}"
        )
    name, limit = ("max_cycles", max_cycles) if max_cycles is not None else ("max_steps", max_steps)
    if limit is None:
        return DEFAULT_MAX_CYCLES
    if isinstance(limit, bool) or not isinstance(limit, int | np.integer) or limit < 1:
        raise ConfigError(f"{name}: must be a positive integer, got {limit!r}")
    return int(limit)


def checked_seed(seed: object) -> int | None:
    """None, or the seed as an int; ValueError (one line) unless a non-negative integer."""
    if seed is None:
        return None
    if isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer or None, got {seed!r}")
    return int(seed)


def weight_indices(actions: Mapping[str, Any], agents: Sequence[str], n: int) -> np.ndarray:
    """(R,) int indices 0..n-1 of the agents' weight actions, in agent order; ValueError
    (one line, naming the agent) for anything that is not one integer in range."""
    chosen = np.empty(len(agents), dtype=np.int64)
    for i, agent in enumerate(agents):
        a = actions[agent]
        value = a.item() if isinstance(a, np.ndarray) and a.shape == () else a
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
            raise ValueError(
                f"actions[{agent!r}]: a weight is one integer index 0..{n - 1}, got {_describe(a)}"
            )
        if not 0 <= value < n:
            raise ValueError(f"actions[{agent!r}]: weights are indices 0..{n - 1}, got {value}")
        chosen[i] = value
    return chosen


def wheel_speeds(actions: Mapping[str, Any], agents: Sequence[str], normalized: bool) -> np.ndarray:
    """(R, 2) float (left, right) wheel actions in agent order; ValueError (one line, naming
    the agent) unless each is two finite numbers."""
    unit = "fractions of the top speed in [-1, 1]" if normalized else "rad/s"
    out = np.empty((len(agents), 2))
    for i, agent in enumerate(agents):
        try:
            a = np.asarray(actions[agent])
        except (ValueError, TypeError):  # ragged sequences
            a = np.asarray(None)
        if a.dtype.kind not in "iuf" or a.shape != (2,):
            raise ValueError(
                f"actions[{agent!r}]: wheels take two numbers (left, right), {unit}, got "
                f"{_describe(actions[agent])}"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"actions[{agent!r}]: wheel speeds must be finite, got {a.tolist()}")
        out[i] = a
    return out


def _describe(value: object) -> str:
    """A short one-line description of a refused action."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} and dtype {value.dtype}"
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."


def backend_snapshot(sim: BatchBackend) -> dict[str, Any]:
    """The picklable state of a backend: {"attributes", "rows"} (see the module docstring)."""
    attrs = {k: v for k, v in vars(sim).items() if k not in REBUILT}
    rows = None
    batch = getattr(sim, "_batch", None)
    if batch is not None:
        rows = {name: batch.bind(name).copy() for name in STATE_FIELDS}
        size = sum(r[0].size for r in rows.values())
        if size != batch.nstate:
            raise RuntimeError(
                f"cannot copy the mujoco backend: its state rows hold {batch.nstate} numbers, "
                f"the fields known here {size} (a MuJoCo with new state fields)"
            )
    return {"attributes": attrs, "rows": rows}


def restore_backend(scenario: Scenario, backend: str, snapshot: dict[str, Any]) -> BatchBackend:
    """A new backend of `scenario` in the state of `snapshot` (from `backend_snapshot`)."""
    attrs = snapshot["attributes"]
    sim = make_batch(scenario, backend, attrs["seeds"])
    vars(sim).update(attrs)
    if snapshot["rows"] is not None:
        for name, values in snapshot["rows"].items():
            sim._batch.bind(name)[:] = values
        # the new batch counts MuJoCo's warnings from zero; a rise from here is a divergence
        sim._warnings_seen = warning_counts(sim._warnings).copy()
    return sim
