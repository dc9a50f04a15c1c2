"""What the museum is: frozen configuration, the paper's presets, TOML overrides, validation.

Every physical quantity is in SI units (m, s, rad, rad/s, kg, N m). A `Scenario` is immutable;
`Scenario.preset` builds the paper's four set-ups and `Scenario.from_toml` / `apply_overrides`
change any field by name. Unknown keys and invalid values raise `ConfigError`, a one-line
message naming the field.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from museum_mj.sim.arena import Arena, SquareRoom, make_arena, start_cells, validate_arena
from museum_mj.sim.errors import ConfigError
from museum_mj.sim.limits import check_memory, check_physical_ranges, check_steps
from museum_mj.sim.params import (
    ALL_ADJUST_RECOVERIES,
    ALL_ADJUST_RULES,
    ALL_ADJUST_SCOPES,
    AllAdjustParams,
    APFParams,
    DriveParams,
    Followed,
    LearningParams,
    RobotSpec,
    TargetParams,
    WanderParams,
)

Group = Literal["homogeneous", "heterogeneous"]
# (n_targets, n_robots). The paper's two set-ups, then its two robot/target ratios (2 as in
# 1t2r, 1 as in 3t3r) at team sizes doubling up to the bound, and the ratio 1/2 (more
# targets than robots, Parker's CMOMMT regime): the scaling study's teams
# (experiments/team_scaling.toml), every one of which fits the paper's 4 m square at the
# start (`Scenario.capacity`: 289 cells).
PRESETS = {
    "1t2r": (1, 2),
    "3t3r": (3, 3),
    "2t4r": (2, 4),
    "4t8r": (4, 8),
    "8t16r": (8, 16),
    "16t32r": (16, 32),
    "4t4r": (4, 4),
    "8t8r": (8, 8),
    "16t16r": (16, 16),
    "32t32r": (32, 32),
    "8t4r": (8, 4),
    "16t8r": (16, 8),
    "32t16r": (32, 16),
}
GROUPS = ("homogeneous", "heterogeneous")

# Team bounds. The exact minimum cover behind the unneeded-robot metric holds each robot's
# observed targets and each target's observers as one int64 bitmask (both engines) and the
# compiled engine keeps them in local arrays of this length; 32 + 32 is also what
# `museum_mj.sim.limits.check_memory` estimates and the tests run on both engines.
MAX_ROBOTS = 32
MAX_TARGETS = 32

# Sane upper bounds: beyond them a value describes no small wheeled robot in a museum.
MAX_ARENA_SIZE = 100.0  # m: a 100 m x 100 m hall, 25 times the paper's 4 m side
MAX_CHASSIS_RADIUS = 1.0  # m: a 2 m wide robot already fills half the paper's museum side
MAX_MASS = 100.0  # kg, for the chassis and for each wheel
MAX_TOP_SPEED = 2.0  # m/s, wheel_radius * max_wheel_speed: a brisk run; 0.30 m/s by default


__all__ = [
    "GROUPS",
    "MAX_ARENA_SIZE",
    "MAX_CHASSIS_RADIUS",
    "MAX_MASS",
    "MAX_ROBOTS",
    "MAX_TARGETS",
    "MAX_TOP_SPEED",
    "PRESETS",
    "AllAdjustParams",
    "APFParams",
    "ConfigError",
    "DriveParams",
    "LearningParams",
    "RobotSpec",
    "Scenario",
    "TargetParams",
    "WanderParams",
]


@dataclass(frozen=True)
class Scenario:
    """A museum set-up. Use `Scenario.preset(name, group)`; fields are documented here.

    Attributes:
        name: preset name, a key of PRESETS such as '1t2r' or '3t3r' (or a custom label).
        n_targets: number of moving targets.
        group: 'homogeneous', or 'heterogeneous' (robot 0 is `fast_factor` times faster).
        robots: one `RobotSpec` per robot.
        arena_size: side of the square museum, m (at most `MAX_ARENA_SIZE`, 100 m); with
            another `arena`, its larger side.
        arena: the floor plan (`museum_mj.sim.arena`): None (the default) is the paper's
            `SquareRoom(arena_size)`; a config sets it as a table `[arena] kind = "gallery"`
            with the museum's fields. Every module asks it for walls, obstacles, start
            cells and free space.
        sensing_range: radius of each robot's 360 deg sensor, m; an open choice (the paper:
            "a 360 degree view within a certain range"). At 0.5 m a robot senses
            0.79 m^2: 2 robots cover 9.8 % and 3 robots 14.7 % of the 16 m^2 museum, "far less"
            as the paper requires.
        control_dt: one control ('simulation') step, s; 32 ms as Webots' usual basic step.
        physics_dt: MuJoCo timestep, s; control_dt must be a whole multiple of it. 16 ms (2
            substeps) is the largest that keeps the wheel-kinematics tests within 3 % and the
            60 s random-command runs free of warnings and tipping (32 ms tilts chassis to
            0.23 rad in collisions; 8 ms halves throughput for 0.4 % better kinematics).
        steps: episode length in control steps (the paper's 20000).
        fast_factor: max-wheel-speed ratio of the fast robot in a heterogeneous group.
        start_clearance: minimum free gap between robots' footprints at the start, m.

    Parameters whose default is None follow the sensing range (`apf.robot_repulsion_range`,
    `apf.target_fade`, `all_adjust.robot_near_target`, `learning.nearby`): `__post_init__`
    resolves them to `museum_mj.sim.params.Followed` values, so a `Scenario` always holds the
    effective values (what the sweep fingerprints) and an explicit value is validated like
    any other. `sensing_range` stays their one home: every build derives them afresh, so
    `dataclasses.replace(sc, sensing_range=0.7)` moves them all to 0.7 (explicit values stay).
    """

    name: str = "1t2r"
    n_targets: int = 1
    group: str = "homogeneous"
    robots: tuple[RobotSpec, ...] = (RobotSpec(), RobotSpec())
    arena_size: float = 4.0
    arena: Arena | None = None
    sensing_range: float = 0.5
    control_dt: float = 0.032
    physics_dt: float = 0.016
    steps: int = 20000
    fast_factor: float = 1.3
    start_clearance: float = 0.10
    targets: TargetParams = field(default_factory=TargetParams)
    apf: APFParams = field(default_factory=APFParams)
    drive: DriveParams = field(default_factory=DriveParams)
    wander: WanderParams = field(default_factory=WanderParams)
    all_adjust: AllAdjustParams = field(default_factory=AllAdjustParams)
    learning: LearningParams = field(default_factory=LearningParams)

    def __post_init__(self) -> None:
        _resolve_defaults(self)
        _validate(self)

    @property
    def n_robots(self) -> int:
        return len(self.robots)

    def robot_values(self, name: str) -> np.ndarray:
        """(R,) array of one `RobotSpec` field over the robots (units of that field)."""
        return np.array([getattr(r, name) for r in self.robots], dtype=float)

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return round(self.control_dt / self.physics_dt)

    @property
    def half_size(self) -> float:
        """Distance from the centre to the nearer wall face, m (the square's half side)."""
        return min(self.museum.half)

    @property
    def museum(self) -> Arena:
        """The floor plan, resolved (never None)."""
        assert self.arena is not None, "resolved by __post_init__"
        return self.arena

    @classmethod
    def preset(cls, name: str = "1t2r", group: str = "homogeneous", **overrides: Any) -> Scenario:
        """A preset of PRESETS: the paper's '1t2r' (1 target, 2 robots) and '3t3r', or a
        larger team ('8t16r': 8 targets, 16 robots); either group."""
        if name not in PRESETS:
            raise ConfigError(f"scenario: unknown preset {name!r}; choose from {sorted(PRESETS)}")
        n_targets, n_robots = PRESETS[name]
        return cls.custom(n_robots, n_targets, group=group, name=name, **overrides)

    @classmethod
    def custom(
        cls,
        n_robots: int,
        n_targets: int,
        group: str = "homogeneous",
        robot: RobotSpec | None = None,
        **overrides: Any,
    ) -> Scenario:
        """A museum with `n_robots` robots of spec `robot` and `n_targets` targets."""
        _integer("n_robots", n_robots, 1)
        _team_bounds(n_robots, n_targets)  # before a robot is made
        if group not in GROUPS:
            raise ConfigError(f"group: must be one of {GROUPS}, got {group!r}")
        base = robot or RobotSpec()
        fast = float(overrides.get("fast_factor", cls.fast_factor))
        # each robot its own colour, unless the caller chose one
        palette = robot is None or robot.rgba == RobotSpec.rgba
        robots = [
            replace(base, rgba=ROBOT_COLOURS[i % len(ROBOT_COLOURS)]) if palette else base
            for i in range(n_robots)
        ]
        if group == "heterogeneous":
            robots[0] = replace(robots[0], max_wheel_speed=base.max_wheel_speed * fast)
        overrides.setdefault("name", f"{n_targets}t{n_robots}r")
        return cls(n_targets=n_targets, group=group, robots=tuple(robots), **overrides)

    @classmethod
    def from_toml(
        cls, path: str | Path, name: str = "1t2r", group: str = "homogeneous"
    ) -> Scenario:
        """A preset with the overrides of a TOML file (see `apply_overrides` for the layout)."""
        return apply_overrides(read_toml(path, "config"), name, group)

    def capacity(self) -> int:
        """How many robots fit at the start: free cells of the start grid
        (`world.start_poses`)."""
        return len(start_grid(self)[2])


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The table of a TOML file; a one-line ConfigError starting with `what` otherwise."""
    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{what}: file not found: {path}") from None
    except IsADirectoryError:
        raise ConfigError(f"{what}: {path} is a folder, not a TOML file") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{what}: {path} is not valid TOML: {err}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{what}: cannot read {path}: {err}") from None


def start_cell_size(sc: Scenario) -> float:
    """Side of a start cell, m: the widest footprint plus `start_clearance`."""
    return 2 * max(r.chassis_radius for r in sc.robots) + sc.start_clearance


def start_grid(sc: Scenario) -> tuple[int, int, np.ndarray]:
    """The grid start poses are drawn from: cells along x and y and the free cells' indices
    (`museum_mj.sim.arena.start_cells`)."""
    return start_cells(sc.museum, start_cell_size(sc))


ROBOT_COLOURS = (
    (0.90, 0.33, 0.10, 1.0),
    (0.12, 0.47, 0.85, 1.0),
    (0.20, 0.65, 0.25, 1.0),
    (0.60, 0.30, 0.75, 1.0),
    (0.95, 0.75, 0.10, 1.0),
    (0.10, 0.70, 0.70, 1.0),
    (0.85, 0.35, 0.60, 1.0),
    (0.45, 0.45, 0.45, 1.0),
)

_SECTIONS = {
    "targets": TargetParams,
    "apf": APFParams,
    "drive": DriveParams,
    "wander": WanderParams,
    "all_adjust": AllAdjustParams,
    "learning": LearningParams,
}


def apply_overrides(table: dict[str, Any], name: str, group: str) -> Scenario:
    """Build a scenario from a preset and a nested dict of overrides.

    Layout: top-level keys are `Scenario` fields, plus `preset` and `n_robots`/`n_targets`
    for custom museums; tables `[robot]` (every robot's `RobotSpec`), `[targets]`, `[apf]`,
    `[drive]`, `[wander]`, `[all_adjust]`, `[learning]`.
    """
    table = dict(table)
    name = table.pop("preset", name)
    group = table.pop("group", group)
    n_targets, n_robots = PRESETS.get(name, (None, None))
    n_targets = table.pop("n_targets", n_targets)
    n_robots = table.pop("n_robots", n_robots)
    if n_targets is None or n_robots is None:
        raise ConfigError(f"preset: unknown preset {name!r}; choose from {sorted(PRESETS)}")
    robot = _section(RobotSpec, table.pop("robot", {}), "robot")
    kwargs: dict[str, Any] = {}
    if "arena" in table:
        kwargs["arena"] = make_arena(table.pop("arena"))
    for key, cls in _SECTIONS.items():
        if key in table:
            kwargs[key] = _section(cls, table.pop(key), key)
    scalar = {f.name for f in fields(Scenario)} - {"robots", "group", "n_targets", "arena",
                                                   *_SECTIONS}  # fmt: skip
    for key, value in table.items():
        if key not in scalar:
            known = sorted(
                scalar | {"preset", "group", "n_robots", "n_targets", "robot", "arena", *_SECTIONS}
            )
            raise ConfigError(f"config: unknown key {key!r}; known: {known}")
        kwargs[key] = _coerce(Scenario, key, value, key)
    return Scenario.custom(n_robots, n_targets, group=group, robot=robot, name=name, **kwargs)


def _section(cls: type, values: Any, where: str) -> Any:
    if not isinstance(values, dict):
        raise ConfigError(f"{where}: expected a table, got {values!r}")
    known = {f.name for f in fields(cls)}
    for key in values:
        if key not in known:
            raise ConfigError(f"{where}.{key}: unknown key; known: {sorted(known)}")
    return cls(**{k: _coerce(cls, k, v, f"{where}.{k}") for k, v in values.items()})


def _coerce(cls: type, key: str, value: Any, where: str) -> Any:
    default = next(f for f in fields(cls) if f.name == key)
    sample = default.default if default.default is not dataclasses.MISSING else None
    if sample is None:  # an optional number whose None follows another field
        if isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        return value
    if isinstance(sample, bool):
        return value
    if isinstance(sample, float) and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if isinstance(sample, int) and isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(sample, str) and isinstance(value, str):
        return value
    if isinstance(sample, tuple) and isinstance(value, list):
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            raise ConfigError(f"{where}: expected a list of numbers, got {value!r}")
        return tuple(float(v) for v in value)
    raise ConfigError(f"{where}: expected {type(sample).__name__}, got {value!r}")


def _is_number(value: Any) -> bool:
    """A real number, and not a bool (True is not 1.0 here)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def _positive(where: str, value: Any, upper: float | None = None, unit: str = "") -> None:
    """A finite number > 0 (and <= `upper` if given)."""
    if not (_is_number(value) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{where}: must be a positive number, got {value!r}")
    if upper is not None and value > upper:
        raise ConfigError(f"{where}: must be at most {upper:g}{unit}, got {value!r}")


def _integer(where: str, value: Any, minimum: int) -> None:
    if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < minimum:
        raise ConfigError(f"{where}: must be an integer >= {minimum}, got {value!r}")


def _team_bounds(n_robots: int, n_targets: Any) -> None:
    """At most MAX_ROBOTS robots and MAX_TARGETS targets (the exact cover's bitmasks)."""
    if n_robots > MAX_ROBOTS:
        raise ConfigError(
            f"n_robots: at most {MAX_ROBOTS} robots (the unneeded-robot metric's exact set "
            f"cover holds robots as bits of one int64), got {n_robots}"
        )
    if _is_number(n_targets) and n_targets > MAX_TARGETS:
        raise ConfigError(
            f"n_targets: at most {MAX_TARGETS} targets (the unneeded-robot metric's exact set "
            f"cover holds targets as bits of one int64), got {n_targets}"
        )


def _choice(where: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(f"{where}: must be one of {', '.join(map(repr, choices))}; got {value!r}")


def _finite_fields(where: str, params: Any) -> None:
    """Refuse NaN, infinities, bools and non-numbers in every numeric field of a dataclass."""
    for f in fields(params):
        if isinstance(f.default, str):  # named choices, checked on their own
            continue
        value = getattr(params, f.name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if not _is_number(v) or not math.isfinite(v):
                raise ConfigError(f"{where}.{f.name}: must be a finite number, got {value!r}")


def _resolve_defaults(sc: Scenario) -> None:
    """Replace the None defaults that follow the sensing range (and the wander strength,
    which follows the drive's force saturation) by their values, in place; the arena None
    by the square of `arena_size`, a config table by its museum, and `arena_size` by the
    museum's larger side."""
    if sc.arena is None:
        if _is_number(sc.arena_size):
            object.__setattr__(sc, "arena", SquareRoom(float(sc.arena_size)))
    else:
        object.__setattr__(sc, "arena", make_arena(sc.arena))
        size = max(sc.arena.width, sc.arena.depth)
        if _is_number(size):
            object.__setattr__(sc, "arena_size", float(size))
    follow = {
        "apf": ("robot_repulsion_range", "target_fade"),
        "all_adjust": ("robot_near_target",),
        "learning": ("nearby",),
    }
    for section, names in follow.items():
        params = getattr(sc, section)
        if not dataclasses.is_dataclass(params):
            continue  # refused by _validate
        unset = {n: _follow(sc.sensing_range) for n in names if _follows(getattr(params, n))}
        if unset:
            object.__setattr__(sc, section, replace(params, **unset))
    # A searching robot drives at top speed whatever the drive's saturation (as before it
    # was a parameter): the saturation is about how weights pull, not how fast robots search.
    if dataclasses.is_dataclass(sc.wander) and _follows(sc.wander.strength):
        saturation = getattr(sc.drive, "force_saturation", None)
        if isinstance(saturation, int | float) and not isinstance(saturation, bool):
            object.__setattr__(sc, "wander", replace(sc.wander, strength=Followed(saturation)))


def _follows(value: object) -> bool:
    """Whether a field follows another parameter: left at None, or derived before."""
    return value is None or isinstance(value, Followed)


def _follow(value: object) -> object:
    """The followed parameter's value, marked as followed (a bad value is left for
    `_validate` to name)."""
    return Followed(value) if _is_number(value) and math.isfinite(value) else value


def _validate(sc: Scenario) -> None:
    for key in ("arena_size", "sensing_range", "control_dt", "physics_dt", "fast_factor"):
        _positive(key, getattr(sc, key))
    if not isinstance(sc.arena, SquareRoom):  # its own sizes first: arena_size follows them
        validate_arena(sc.museum, MAX_ARENA_SIZE)
    _positive("arena_size", sc.arena_size, MAX_ARENA_SIZE, " m")
    validate_arena(sc.museum, MAX_ARENA_SIZE)
    if not (_is_number(sc.start_clearance) and math.isfinite(sc.start_clearance)):
        raise ConfigError(f"start_clearance: must be a finite number, got {sc.start_clearance!r}")
    for key, cls in _SECTIONS.items():
        if not isinstance(getattr(sc, key), cls):
            raise ConfigError(f"{key}: expected {cls.__name__}, got {getattr(sc, key)!r}")
        _finite_fields(key, getattr(sc, key))
    if not isinstance(sc.robots, tuple) or not all(isinstance(r, RobotSpec) for r in sc.robots):
        raise ConfigError(f"robots: expected a tuple of RobotSpec, got {sc.robots!r}")
    for robot in sc.robots:
        _finite_fields("robot", robot)
        if len(robot.rgba) != 4 or not all(0 <= c <= 1 for c in robot.rgba):
            raise ConfigError(f"robot.rgba: need 4 values in [0, 1], got {robot.rgba!r}")
    if sc.n_robots < 1:
        raise ConfigError("n_robots: must be at least 1")
    _integer("n_targets", sc.n_targets, 1)
    _team_bounds(sc.n_robots, sc.n_targets)
    check_physical_ranges(sc)  # each on its own (museum_mj.sim.limits) before relations
    if sc.group not in GROUPS:
        raise ConfigError(f"group: must be one of {GROUPS}, got {sc.group!r}")
    if sc.start_clearance < 0:
        raise ConfigError(f"start_clearance: must be >= 0, got {sc.start_clearance!r}")
    check_steps(sc.steps)
    ratio = sc.control_dt / sc.physics_dt
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise ConfigError(
            f"control_dt: {sc.control_dt} s is not a whole number of physics_dt "
            f"{sc.physics_dt} s steps (ratio {ratio:.6g})"
        )
    if sc.sensing_range >= sc.half_size:
        raise ConfigError(f"sensing_range: {sc.sensing_range} m must be below half the arena")
    for i, robot in enumerate(sc.robots):
        for f in fields(RobotSpec):
            if f.name != "rgba":
                _positive(f"robot.{f.name} (robot {i})", getattr(robot, f.name))
        _positive(
            f"robot.chassis_radius (robot {i})", robot.chassis_radius, MAX_CHASSIS_RADIUS, " m"
        )
        if robot.wheel_radius >= robot.chassis_radius:
            raise ConfigError(
                f"robot.wheel_radius (robot {i}): {robot.wheel_radius} m must be below "
                f"chassis_radius {robot.chassis_radius} m (a wheel larger than its robot)"
            )
        if robot.axle_length / 2 >= robot.chassis_radius:
            raise ConfigError(f"robot.axle_length (robot {i}): wheels must sit inside the chassis")
        for name in ("chassis_mass", "wheel_mass"):
            _positive(f"robot.{name} (robot {i})", getattr(robot, name), MAX_MASS, " kg")
        if robot.max_speed > MAX_TOP_SPEED:
            raise ConfigError(
                f"robot.max_wheel_speed (robot {i}): top speed wheel_radius * max_wheel_speed = "
                f"{robot.max_speed:.4g} m/s exceeds {MAX_TOP_SPEED:g} m/s"
            )
    if sc.n_robots > sc.capacity():
        raise ConfigError(
            f"n_robots: {sc.n_robots} robots do not fit in the museum ({sc.arena_size:g} m) "
            f"(at most {sc.capacity()} with start_clearance {sc.start_clearance} m)"
        )
    for name in ("speed", "heading_noise", "radius"):
        _positive(f"targets.{name}", getattr(sc.targets, name))
    if sc.targets.speed >= min(r.max_speed for r in sc.robots):
        raise ConfigError("targets.speed: must be below the robots' top speed")
    if sc.targets.radius >= sc.half_size:
        raise ConfigError(f"targets.radius: must be below half the arena, got {sc.targets.radius}")
    for f in fields(APFParams):
        _positive(f"apf.{f.name}", getattr(sc.apf, f.name))
    a = sc.apf
    if not a.target_too_close < a.target_hold <= a.target_fade <= sc.sensing_range:
        raise ConfigError(
            "apf.target_hold: need target_too_close < target_hold <= target_fade <= sensing_range"
        )
    if not sc.apf.robot_repulsion_full < sc.apf.robot_repulsion_range:
        raise ConfigError("apf.robot_repulsion_range: must exceed robot_repulsion_full")
    if not sc.apf.wall_repulsion_full < sc.apf.wall_repulsion_range:
        raise ConfigError("apf.wall_repulsion_range: must exceed wall_repulsion_full")
    _positive("drive.turn_gain", sc.drive.turn_gain)
    _positive("drive.force_saturation", sc.drive.force_saturation)
    if sc.drive.min_force < 0:
        raise ConfigError(f"drive.min_force: must be >= 0, got {sc.drive.min_force!r}")
    if not 0 <= sc.wander.turn_probability <= 1:
        raise ConfigError("wander.turn_probability: must lie in [0, 1]")
    _positive("wander.strength", sc.wander.strength)
    aa = sc.all_adjust
    if not 0 < aa.decrease_ratio < 1:
        raise ConfigError("all_adjust.decrease_ratio: must lie in (0, 1)")
    _choice("all_adjust.rule", aa.rule, ALL_ADJUST_RULES)
    _choice("all_adjust.scope", aa.scope, ALL_ADJUST_SCOPES)
    _choice("all_adjust.recovery", aa.recovery, ALL_ADJUST_RECOVERIES)
    _positive("all_adjust.robot_near_target", aa.robot_near_target)
    _positive("all_adjust.min_weight", aa.min_weight)
    if aa.min_weight > 1:
        raise ConfigError(f"all_adjust.min_weight: must be at most 1, got {aa.min_weight!r}")
    lp = sc.learning
    if len(lp.actions) < 1 or any(a <= 0 for a in lp.actions):
        raise ConfigError(f"learning.actions: need positive weights, got {lp.actions!r}")
    _integer("learning.reselect_steps", lp.reselect_steps, 1)
    if not lp.exploration >= 0:
        raise ConfigError(f"learning.exploration: must be >= 0, got {lp.exploration!r}")
    _positive("learning.nearby", lp.nearby)
    _choice("learning.credit", lp.credit, ("previous", "current"))
    _integer("learning.max_count", lp.max_count, 1)
    check_memory(sc, 1)  # one episode must fit; batches are checked where they are built
