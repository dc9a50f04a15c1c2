"""Documented ranges of the physical parameters, and the memory a batch may take.

A configuration is checked against both before anything is built, so an absurd value is a
one-line `ConfigError` naming the parameter instead of robots that never move
(`wheel_armature = 1e300`), a run that never ends (`physics_dt = 1e-9`: 32 million MuJoCo
steps per control step) or a traceback from numpy's allocator (`n_targets = 10000000`).

`PHYSICAL_RANGES` gives each parameter's closed range [low, high] in its unit, with the reason
for the bounds. The bounds are wide (one to two orders of magnitude around the defaults): they
refuse what describes no small wheeled robot in a museum, not what is merely unusual.
Further relations (wheel inside the chassis, targets slower than robots, a whole number of
physics steps per control step) are checked in `museum_mj.sim.scenario`.

`MAX_BATCH_BYTES` bounds the arrays of one batch of episodes stepped together (the sweep's
batches hold at most 100 episodes); `batch_bytes` estimates them from the configuration and a
weight policy may declare its own tables through a `memory_bytes(scenario, n_episodes)`
class method (the concurrent learner does).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from museum_mj.sim.errors import ConfigError
from museum_mj.sim.seeding import DRAW_BLOCK


class Museum(Protocol):
    """What these checks read of a `museum_mj.sim.scenario.Scenario` (which calls them)."""

    @property
    def n_robots(self) -> int: ...

    n_targets: int
    control_dt: float
    physics_dt: float
    fast_factor: float
    robots: Sequence[Any]
    targets: Any


@dataclass(frozen=True)
class Range:
    low: float
    high: float
    unit: str
    why: str


PHYSICAL_RANGES: dict[str, Range] = {
    "control_dt": Range(1e-3, 1.0, "s", "1 ms to 1 s; Webots' basic step is 32 ms"),
    "physics_dt": Range(1e-4, 0.05, "s", "MuJoCo's timestep; 16 ms is stable, 32 ms tilts"),
    "robot.wheel_radius": Range(1e-3, 0.5, "m", "e-puck 0.0205 m; default 0.03 m"),
    "robot.axle_length": Range(2e-3, 2.0, "m", "the track; default 0.10 m"),
    "robot.chassis_radius": Range(5e-3, 1.0, "m", "the footprint; default 0.065 m"),
    "robot.chassis_mass": Range(1e-3, 100.0, "kg", "default 0.5 kg"),
    "robot.wheel_mass": Range(1e-4, 100.0, "kg", "each wheel; default 0.05 kg"),
    "robot.wheel_friction": Range(1e-3, 10.0, "", "wheel-floor sliding friction; default 1.0"),
    "robot.wheel_armature": Range(
        0.0, 0.1, "kg m^2", "reflected motor inertia; default 0.001, 0.1 takes 10 s to spin up"
    ),
    "robot.motor_gain": Range(1e-4, 10.0, "N m s/rad", "velocity-servo kv; default 0.05"),
    "robot.motor_torque_limit": Range(1e-4, 100.0, "N m", "default 0.1 N m"),
    "robot.max_wheel_speed": Range(1e-2, 1e3, "rad/s", "default 10 rad/s"),
    "targets.speed": Range(1e-4, 2.0, "m/s", "default 0.10 m/s, below the robots' top speed"),
    "targets.heading_noise": Range(0.0, 100.0, "rad/sqrt(s)", "default 0.6"),
    "fast_factor": Range(0.1, 10.0, "", "fast robot's speed ratio; default 1.3"),
}

MAX_SUBSTEPS = 1000  # physics steps per control step; the default is 2
MAX_STEPS = 10_000_000  # control steps per episode (89 h of museum time); memory does not grow
MAX_BATCH_BYTES = 2 * 1024**3  # bytes of arrays for one batch of episodes stepped together
DRAWN_BYTES = 8 * DRAW_BLOCK  # per episode and number drawn per step: one float64 block


def check_steps(value: object, where: str = "steps") -> int:
    """The one rule for an episode's length, wherever it comes from (a scenario, a run, a
    grid, a command line): an integer in [1, MAX_STEPS] control steps (booleans refused);
    else a one-line ConfigError naming `where`."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ConfigError(f"{where}: must be a positive integer, got {value!r}")
    if value > MAX_STEPS:
        raise ConfigError(f"{where}: at most {MAX_STEPS} control steps, got {value!r}")
    return int(value)


def check_range(name: str, value: float) -> None:
    """ConfigError naming `name` unless `value` lies in PHYSICAL_RANGES[name]."""
    r = PHYSICAL_RANGES[name]
    if not r.low <= value <= r.high:
        unit = f" {r.unit}" if r.unit else ""
        raise ConfigError(
            f"{name}: {value!r}{unit} is outside its range [{r.low:g}, {r.high:g}]{unit} ({r.why})"
        )


def check_physical_ranges(sc: Museum) -> None:
    """Every parameter of PHYSICAL_RANGES (of every robot), and the substep count."""
    for name in PHYSICAL_RANGES:
        section, _, field = name.rpartition(".")
        if section == "robot":
            for i, robot in enumerate(sc.robots):
                try:
                    check_range(name, getattr(robot, field))
                except ConfigError as err:
                    raise ConfigError(f"{err} (robot {i})") from None
        else:
            owner = getattr(sc, section) if section else sc
            check_range(name, getattr(owner, field))
    substeps = sc.control_dt / sc.physics_dt
    if substeps > MAX_SUBSTEPS:
        raise ConfigError(
            f"physics_dt: {sc.physics_dt!r} s gives {substeps:.3g} physics steps per control "
            f"step of {sc.control_dt!r} s; at most {MAX_SUBSTEPS}"
        )


def batch_bytes(sc: Museum, n_episodes: int) -> dict[str, int]:
    """Estimated bytes of one batch's own arrays, by the parameter that sizes them.

    Sensing and the APF hold (E, R, M), (E, R, R) and (E, R, 4) positions and masks plus
    their temporaries (about 200 bytes per robot and object); the unneeded-robot metric's
    exact cover (`museum_mj.metrics.minimum_cover_size`) an (E, R, M) int64 copy of the
    coverage and (E, R) bitmasks, nothing that grows with 2^R. At the bound
    (`museum_mj.sim.scenario.MAX_ROBOTS` = `MAX_TARGETS` = 32) a batch of 100 episodes is
    about 44 MB of these. Then each episode's numbers pre-drawn for `DRAW_BLOCK` steps
    (`DRAWN_BYTES` per number drawn per step: both engines hold one block, each episode's
    next drawn in place): the targets' heading steps and wander's uniforms, 39 MB at the
    bound, and the learner's uniforms with its tables (`ConcurrentLearner.memory_bytes`: 54
    MB); 138 MB in all, far below MAX_BATCH_BYTES. Not counted: MuJoCo's own buffers, which
    its backend allocates per episode; for 32 robots and 32 targets (measured, MuJoCo 3) the
    model is 0.6 MB, each MjData 1 MB when made and about 6 MB resident once robots touch,
    within a 29 MB reserve for contacts.
    """
    R, M = sc.n_robots, sc.n_targets
    drawn = DRAWN_BYTES * n_episodes  # per number drawn per step: targets' M, wander's 2 R
    return {
        "n_targets": 208 * n_episodes * R * M + drawn * M,
        "n_robots": 200 * n_episodes * R * (R + 4) + 8 * n_episodes * R + drawn * 2 * R,
    }


def check_memory(sc: Museum, n_episodes: int, extra: dict[str, int] | None = None) -> None:
    """ConfigError naming the parameter that needs most, if a batch of `n_episodes` episodes
    would take more than MAX_BATCH_BYTES.

    Args:
        extra: a weight policy's own arrays, by parameter (its `memory_bytes`).
    """
    parts = batch_bytes(sc, n_episodes)
    for name, size in (extra or {}).items():
        parts[name] = parts.get(name, 0) + size
    total = sum(parts.values())
    if total > MAX_BATCH_BYTES:
        name = max(parts, key=parts.__getitem__)
        raise ConfigError(
            f"{name}: a batch of {n_episodes} episode(s) would need about {total / 1024**3:.1f} "
            f"GiB of arrays ({parts[name] / 1024**3:.1f} GiB from {name}), over the "
            f"{MAX_BATCH_BYTES / 1024**3:g} GiB limit"
        )
