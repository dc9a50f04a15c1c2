"""Grid files: what a sweep runs, and the fingerprint that names each configuration.

A grid is a TOML file (`experiments/paper.toml`, `experiments/smoke.toml`):

    name = "paper"                          # default output folder experiments/results/<name>
    scenarios = ["1t2r", "3t3r"]            # the paper's presets
    groups = ["homogeneous", "heterogeneous"]
    modes = ["apf", "all-adjust", "learning"]   # or package.module:ClassName
    backends = ["kinematic", "mujoco"]
    engine = "compiled"                     # optional: or "reference" (the NumPy controllers)
    episodes = 100                          # seeds first_seed .. first_seed + episodes - 1
    first_seed = 0
    steps = 20000                           # control steps per episode

    [variants.nearby_040]                   # optional named variants: scenario overrides in
    learning = { nearby = 0.40 }            # the keys of a --config file

Without `engine` each mode runs on its own default engine (`museum_mj.episode.resolve_engine`:
compiled for the paper's modes, reference for a plug-in policy, which "compiled" refuses).
Without `[variants]` the grid has one variant, "default", with no overrides. Every variant
runs on every (scenario, group, mode, backend). The grid's name and its variants' names
become folder and file names, so they must be safe tokens (`museum_mj.lab.schema.TOKEN`:
letters, digits, '_', '-', '.'); anything else (`/../../x`) is refused when the grid loads.

A configuration is (variant, scenario, group) with its steps; its **fingerprint** is a stable
hash of the fully resolved `Scenario` (every parameter after preset, variant and --config
overrides, with the episode length), so two rows with the same fingerprint were made under
exactly the same museum and controllers.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import tomli_w

from museum_mj.lab.schema import TOKEN, TOKEN_RULE, show
from museum_mj.sim import limits
from museum_mj.sim.scenario import (
    GROUPS,
    PRESETS,
    ConfigError,
    Scenario,
    apply_overrides,
    read_toml,
)

MAX_EPISODES = 100_000  # per configuration; episodes run in batches of at most BATCH_EPISODES
MAX_STEPS = limits.MAX_STEPS  # control steps per episode (`museum_mj.sim.limits.check_steps`)
BATCH_EPISODES = 100  # episodes stepped together: memory is bounded by this, not --episodes
# Keys a grid owns: set them in the grid, not in a variant or --config (they would mislabel rows).
GRID_KEYS = ("preset", "group", "n_robots", "n_targets", "steps", "name")
_FIELDS = {
    *("name", "scenarios", "groups", "modes", "backends", "engine"),
    *("episodes", "first_seed", "steps"),
}


@dataclass(frozen=True)
class Grid:
    """A parsed grid file; see the module docstring for the keys."""

    name: str
    scenarios: tuple[str, ...]
    groups: tuple[str, ...] = GROUPS
    modes: tuple[str, ...] = ("apf", "all-adjust", "learning")
    backends: tuple[str, ...] = ("kinematic", "mujoco")
    engine: str | None = None  # None: each mode's default (`museum_mj.episode.resolve_engine`)
    episodes: int = 100
    first_seed: int = 0
    steps: int = 20000
    variants: dict[str, dict[str, Any]] = field(default_factory=lambda: {"default": {}})

    @property
    def seeds(self) -> range:
        return range(self.first_seed, self.first_seed + self.episodes)


@dataclass(frozen=True)
class Configuration:
    """One (variant, scenario, group) of a grid, resolved: the scenario every mode and backend
    of it runs, and the overrides (variant, then --config) that made it from the preset."""

    variant: str
    scenario: Scenario
    overrides: dict[str, Any]
    fingerprint: str

    @property
    def label(self) -> tuple[str, str, str]:
        return (self.variant, self.scenario.name, self.scenario.group)


def positive_count(where: str, value: Any, upper: int) -> int:
    """An integer in [1, upper] (booleans refused), else a one-line ConfigError."""
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= upper:
        raise ConfigError(f"{where}: must be an integer in [1, {upper}], got {value!r}")
    return value


def string_list(where: str, value: Any, allowed: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """A grid file's non-empty list of strings at `where`, each one of `allowed` if given, as
    a tuple (ConfigError in one line otherwise); the sweep's and the encounter grid's reader."""
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where}: must be a non-empty list of strings, got {value!r}")
    if allowed is not None:
        for v in value:
            if v not in allowed:
                raise ConfigError(f"{where}: unknown {v!r}; choose from {list(allowed)}")
    if len(set(value)) != len(value):
        raise ConfigError(f"{where}: repeated entries in {value!r}")
    return tuple(value)


def read_grid(
    path: Path, what: str, fields: set[str], tables: str
) -> tuple[dict[str, Any], str, Any]:
    """A grid file of any kind (a sweep's, an encounter grid): (its keys but the named
    tables, its name, the named tables `tables` as found, default {"default": {}}). Unknown
    keys and a name that is not a safe token are one-line ConfigErrors."""
    table = read_toml(path, what)
    named = table.pop(tables, {"default": {}})
    unknown = set(table) - fields
    if unknown:
        raise ConfigError(f"grid: unknown key {sorted(unknown)[0]!r}; known: {sorted(fields)}")
    name = table.get("name", Path(path).stem)
    if not isinstance(name, str) or not TOKEN.fullmatch(name):
        raise ConfigError(f"grid.name: must be a name of {TOKEN_RULE} characters, got {show(name)}")
    return table, name, named


def override_tables(
    named: Any, tables: str, own: tuple[str, ...] = ()
) -> dict[str, tuple[dict[str, Any], dict[str, Any]]]:
    """grid.<tables>'s named override tables, each checked (a safe name, a table, no key a
    grid owns: `check_overrides`): name -> (overrides, its `own` keys taken out first)."""
    if not isinstance(named, dict) or not named:
        raise ConfigError(f"grid.{tables}: must be a table of named override tables")
    out = {}
    for tname, over in named.items():
        if not TOKEN.fullmatch(tname):
            raise ConfigError(
                f"grid.{tables}: {show(tname)} is not a name of {TOKEN_RULE} characters"
            )
        if not isinstance(over, dict):
            raise ConfigError(f"grid.{tables}.{tname}: must be a table of overrides")
        over = dict(over)
        mine = {key: over.pop(key) for key in own if key in over}
        check_overrides(over, f"grid.{tables}.{tname}")
        out[tname] = (over, mine)
    return out


def load_grid(path: Path) -> Grid:
    """Parse and check a grid file; any problem is a one-line ConfigError."""
    from museum_mj.episode import ENGINES
    from museum_mj.sim.backends import BACKENDS

    table, name, variants = read_grid(path, "grid", _FIELDS, "variants")
    if "scenarios" not in table:
        raise ConfigError("grid.scenarios: missing (a list of presets such as ['1t2r'])")
    engine = table.get("engine")
    if engine is not None and (not isinstance(engine, str) or engine not in ENGINES):
        raise ConfigError(f"grid.engine: must be one of {list(ENGINES)}, got {show(engine)}")
    checked = override_tables(variants, "variants")
    grid = Grid(
        name=name,
        scenarios=string_list("grid.scenarios", table["scenarios"], tuple(PRESETS)),
        groups=string_list("grid.groups", table.get("groups", list(GROUPS)), GROUPS),
        modes=string_list("grid.modes", table.get("modes", list(Grid.modes))),
        backends=string_list(
            "grid.backends", table.get("backends", list(Grid.backends)), tuple(BACKENDS)
        ),
        engine=engine,
        episodes=positive_count("grid.episodes", table.get("episodes", 100), MAX_EPISODES),
        first_seed=seed_number("grid.first_seed", table.get("first_seed", 0)),
        steps=limits.check_steps(table.get("steps", 20000), "grid.steps"),
        variants={vname: over for vname, (over, _) in checked.items()},
    )
    return grid


def seed_number(where: str, value: Any) -> int:
    """A grid file's seed at `where`: an integer in [0, 2^63) (ConfigError otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**63:
        raise ConfigError(f"{where}: must be a non-negative integer, got {value!r}")
    return value


def parse_seeds(text: str) -> tuple[int, int]:
    """'A:B' -> (first seed A, episodes B - A): seeds A .. B-1."""
    first, sep, stop = text.partition(":")
    try:
        a, b = int(first), int(stop)
    except ValueError:
        raise ConfigError(f"--seeds: expected A:B (seeds A to B-1), got {text!r}") from None
    if not sep or a < 0 or b <= a:
        raise ConfigError(f"--seeds: expected A:B with 0 <= A < B, got {text!r}")
    positive_count("--seeds", b - a, MAX_EPISODES)
    return a, b - a


def check_overrides(table: dict[str, Any], where: str) -> None:
    """Refuse the keys a grid owns (preset, group, counts, steps) in a variant or --config."""
    for key in GRID_KEYS:
        if key in table:
            raise ConfigError(
                f"{where}: {key!r} is set by the grid (scenarios, groups, steps) or the "
                "command line, not by overrides"
            )


def merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """Nested override tables: `extra` wins, key by key."""
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def resolved(scenario: Scenario) -> dict[str, Any]:
    """Every parameter of a scenario as plain JSON types (tuples as lists). The paper's
    square museum is its `arena_size`, as before museums had a floor plan (so its
    fingerprints stay); any other museum is its fields and its `kind`."""
    from museum_mj.sim.arena import SquareRoom, arena_kind

    out = json.loads(json.dumps(asdict(scenario)))
    arena = scenario.museum
    if type(arena) is SquareRoom:
        del out["arena"]
    else:
        out["arena"] = {"kind": arena_kind(arena), **out["arena"]}
    return out


def fingerprint(scenario: Scenario) -> str:
    """A stable 16-hex-digit hash of the fully resolved scenario (steps included)."""
    text = json.dumps(resolved(scenario), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def configurations(
    grid: Grid, steps: int, config: dict[str, Any] | None = None
) -> list[Configuration]:
    """Every (variant, scenario, group) of the grid, resolved, with `config` applied last."""
    out = []
    for (vname, over), preset, group in itertools.product(
        grid.variants.items(), grid.scenarios, grid.groups
    ):
        table = merge(over, config or {})
        try:
            sc = replace(apply_overrides(table, preset, group), steps=steps)
        except ConfigError as err:
            raise ConfigError(f"variant {vname!r} ({preset} {group}): {err}") from None
        c = Configuration(vname, sc, table, fingerprint(sc))
        twin = next((o for o in out if o.fingerprint == c.fingerprint), None)
        if twin is not None:  # their rows would share keys: doubled episodes, pooled reports
            raise ConfigError(
                f"variants {twin.variant!r} and {vname!r} give the same configuration "
                f"({preset} {group}); drop one"
            )
        out.append(c)
    return out


def differences(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    """'key: old -> new' for every parameter that differs between two resolved scenarios."""
    lines = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        where = f"{prefix}{key}"
        if isinstance(a, dict) and isinstance(b, dict):
            lines += differences(a, b, where + ".")
        elif a != b:
            lines.append(f"{where}: {a!r} -> {b!r}")
    return lines


def to_toml(table: dict[str, Any]) -> str:
    """Overrides as a TOML file `--config` reads back (scalars, lists, nested tables).

    Written by tomli-w, which quotes every key and string: overrides read from someone
    else's configs.json cannot add keys or tables of their own. ConfigError for a value TOML
    has no way to write (null, for one).
    """
    try:
        return tomli_w.dumps(table)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"config: cannot write the overrides as TOML: {err}") from None
