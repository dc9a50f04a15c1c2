"""The encounter experiment (issue 15): how a pair of robots on one target comes apart.

    python -m museum_mj.encounters experiments/encounters.toml [--out DIR] [--backend B]

Two robots with fixed attraction weights (w1, w2) start inside the sensing range of one
moving target and run on the compiled engine (`engine.episodes.run_fixed_weights`) until
the pair exits state (1, 1), the first step of either separation event of
`museum_mj.lab.separation`, or a cap of control steps:

- "target": one robot loses the target (which robot: `target_leaver`);
- "robots": the robots lose each other (`robots_leaver`: the one that lost the target then,
  else the one farther from it).

The two are competing risks (`Watch`): a row has the exit's `time` in joint control steps
and which events happened at it (`target_observed`, `robots_observed`; both can); an
encounter without an exit by the cap is censored there (`museum_mj.lab.hazards`,
`museum_mj.lab.encounter_report`).

**The start** (`encounter_start`): the target where each episode's stream places it in every
run (`sim.targets`), then each robot at a uniform point of the disc of radius
`start_reach` x the sensing range around it and a uniform heading, drawn from the episode's
start stream and drawn again until the two footprints are `start_clearance` apart, within
that reach of each other and inside the museum. The target's walk, wander and the physics
are each episode's own, as in every run; every cell (w1, w2) runs the same seeds, so the
cells differ only in the weights (common random numbers).

**A grid** (TOML):

    name = "encounters"                  # default folder experiments/results/<name>
    groups = ["homogeneous", "heterogeneous"]
    backends = ["kinematic"]             # each reading's default
    weights = [0.5, 1.0, 1.5]            # the learner's actions: every (w1, w2) is a cell
    encounters = 200                     # per cell: seeds first_seed .. first_seed + n - 1
    first_seed = 0
    cap = 20000                          # control steps (the paper's episode)
    start_reach = 0.8                    # of the sensing range

    [readings.default]                   # scenario overrides, as a sweep's variants
    backends = ["kinematic", "mujoco"]   # optional: this reading's backends ...
    groups = ["heterogeneous"]           # ... and groups (of the grid's)
    [readings.fade_035]
    apf = { target_fade = 0.35 }

The scenario is the 1t2r preset (one target, two robots; in the heterogeneous group robot 0
is the fast one). A configuration is (reading, group); its fingerprint hashes the resolved
scenario (with `steps` = the cap) and the start reach. Rows are appended to
OUT/results.jsonl one batch at a time and flushed; a rerun skips the (fingerprint, backend,
w1, w2, seed, cap) rows present, refuses a folder of another grid or version or one whose
rows were made under another configuration of the same name, cuts a torn last line off
first, and holds the folder's lock. An encounter gives the same row alone or in any batch.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from museum_mj import __version__
from museum_mj.lab import grid as grids
from museum_mj.lab.schema import TOKEN, show
from museum_mj.lab.separation import BOTH, NONE, robots_lost, target_lost
from museum_mj.sim import backend_table
from museum_mj.sim.arena import free
from museum_mj.sim.limits import check_steps
from museum_mj.sim.scenario import ConfigError, Scenario, apply_overrides
from museum_mj.sim.seeding import episode_streams
from museum_mj.sim.targets import start_uniforms

PRESET = "1t2r"  # one target, two robots: an encounter is a pair
KINDS = ("target", "robots")
ROW_KEYS = ("fingerprint", "backend", "w1", "w2", "seed", "cap")
# Encounters stepped together: the twin (one process) takes the whole grid of a reading; a
# thread-pool backend (MuJoCo) as many as keep its batch within its max_batch and memory
BATCH = {"process": 1800, "pool": 200}
_FIELDS = {"name", "groups", "backends", "weights", "encounters", "first_seed", "cap",
           "start_reach"}  # fmt: skip
OWN = ("backends", "groups")  # a reading's own keys beside its overrides
_TRIES = 10_000  # draws of a start before the museum is called too small for it


@dataclass(frozen=True)
class Reading:
    """One reading of the paper: its overrides, and the backends and groups it runs on."""

    name: str
    overrides: dict[str, Any]
    backends: tuple[str, ...]
    groups: tuple[str, ...] | None = None  # None: the grid's


@dataclass(frozen=True)
class EncounterGrid:
    """A parsed encounter grid; the module docstring gives the keys and units."""

    name: str
    readings: tuple[Reading, ...]
    groups: tuple[str, ...] = ("homogeneous", "heterogeneous")
    weights: tuple[float, ...] = (0.5, 1.0, 1.5)
    encounters: int = 200
    first_seed: int = 0
    cap: int = 20000
    start_reach: float = 0.8

    @property
    def seeds(self) -> range:
        return range(self.first_seed, self.first_seed + self.encounters)

    @property
    def cells(self) -> list[tuple[float, float]]:
        return list(itertools.product(self.weights, repeat=2))


@dataclass(frozen=True)
class EncounterConfig:
    """One (reading, group): the scenario its encounters run and its fingerprint."""

    reading: Reading
    scenario: Scenario = field(repr=False)
    fingerprint: str

    @property
    def label(self) -> tuple[str, str]:
        return (self.reading.name, self.scenario.group)


def load_encounter_grid(path: Path) -> EncounterGrid:
    """Parse and check an encounter grid; any problem is a one-line ConfigError."""
    from museum_mj.sim.backends import BACKENDS
    from museum_mj.sim.scenario import GROUPS

    table, name, readings = grids.read_grid(path, "encounter grid", _FIELDS, "readings")
    backends = grids.string_list("grid.backends", table.get("backends", ["kinematic"]),
                              tuple(BACKENDS))  # fmt: skip
    weights = table.get("weights", [0.5, 1.0, 1.5])
    if (not isinstance(weights, list) or len(weights) < 2 or len(set(weights)) != len(weights)
            or not all(_number(w) and 0 <= w <= 10 for w in weights)):  # fmt: skip
        raise ConfigError(f"grid.weights: need >= 2 distinct numbers in [0, 10], got {weights!r}")
    reach = table.get("start_reach", 0.8)
    if not _number(reach) or not 0.1 <= reach <= 1.0:
        raise ConfigError(f"grid.start_reach: need a number in [0.1, 1.0], got {show(reach)}")
    parsed = []
    for rname, (over, mine) in grids.override_tables(readings, "readings", OWN).items():
        own = mine.get("backends", list(backends))
        groups = mine.get("groups")
        own = grids.string_list(f"grid.readings.{rname}.backends", own, tuple(BACKENDS))
        if groups is not None:
            groups = grids.string_list(f"grid.readings.{rname}.groups", groups, GROUPS)
        parsed.append(Reading(rname, over, own, groups))
    return EncounterGrid(
        name=name,
        readings=tuple(parsed),
        groups=grids.string_list("grid.groups", table.get("groups", list(GROUPS)), GROUPS),
        weights=tuple(float(w) for w in sorted(weights)),
        encounters=grids.positive_count(
            "grid.encounters", table.get("encounters", 200), grids.MAX_EPISODES
        ),  # fmt: skip
        first_seed=grids.seed_number("grid.first_seed", table.get("first_seed", 0)),
        cap=check_steps(table.get("cap", 20000), "grid.cap"),
        start_reach=float(reach),
    )


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def configurations(grid: EncounterGrid) -> list[EncounterConfig]:
    """Every (reading, group) of the grid, resolved on the 1t2r preset with steps = cap."""
    out = []
    for reading, group in itertools.product(grid.readings, grid.groups):
        if reading.groups is not None and group not in reading.groups:
            continue
        try:
            sc = replace(apply_overrides(reading.overrides, PRESET, group), steps=grid.cap)
        except ConfigError as err:
            raise ConfigError(f"reading {reading.name!r} ({group}): {err}") from None
        out.append(EncounterConfig(reading, sc, fingerprint(sc, grid.start_reach)))
    return out


def fingerprint(sc: Scenario, start_reach: float) -> str:
    """A stable 16-hex-digit hash of the resolved scenario and the start reach."""
    text = json.dumps({"scenario": grids.resolved(sc), "start_reach": start_reach},
                      sort_keys=True, separators=(",", ":"))  # fmt: skip
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def encounter_start(sc: Scenario, seed: int, start_reach: float = 0.8) -> np.ndarray:
    """The start poses (2, 3) of encounter `seed`: x [m], y [m], yaw [rad] (module doc)."""
    streams = episode_streams(seed)
    bound = np.array(sc.museum.half) - sc.targets.radius
    target = (start_uniforms(sc, streams.targets)[0, :2] * 2 - 1) * bound
    radius = sc.robot_values("chassis_radius")
    reach = start_reach * sc.sensing_range
    rng = streams.start
    for _ in range(_TRIES):
        rho = reach * np.sqrt(rng.random(2))
        phi, yaw = rng.uniform(-np.pi, np.pi, (2, 2))
        xy = target + rho[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
        gap = float(np.hypot(*(xy[0] - xy[1])))
        inside = free(sc.museum, xy, radius + sc.start_clearance).all()
        if inside and radius.sum() + sc.start_clearance <= gap <= reach:
            return np.column_stack([xy, yaw])
    raise ConfigError(f"no encounter start found for seed {seed} in {_TRIES} draws")


class Watch:
    """The exit of every encounter of a batch from the readings after each step
    (`run_fixed_weights`'s `until`), `chunk` steps at a time through
    `museum_mj.lab.separation`; says stop once every encounter has exited.

    The exit is the first step of either event: the pair leaves state (1, 1) there. The two
    events are competing risks: at the exit, each event that happened at that step is
    observed (both can), with its leaver; the other is censored at the exit, since the
    encounter, a pair sharing a target, is over. An encounter that never exits is censored
    at the cap in both. So each encounter's row is its own, whatever the batch."""

    def __init__(self, n: int, cap: int, chunk: int = 256):
        self.cap, self.chunk, self.offset = cap, chunk, 0
        self.target_seen = np.zeros((chunk, n, 2, 1), bool)
        self.robot_seen = np.zeros((chunk, n, 2, 2), bool)
        self.distance = np.zeros((chunk, n, 2))
        self.exited = np.zeros(n, bool)
        self.time = np.full(n, cap)
        self.observed = {k: np.zeros(n, bool) for k in KINDS}
        self.leaver = {k: np.full(n, NONE) for k in KINDS}

    def __call__(self, t: int, views: dict[str, np.ndarray]) -> bool:
        k = t - self.offset
        self.target_seen[k] = views["target_seen"]
        self.robot_seen[k] = views["robot_seen"]
        gap = views["target_pos"][:, :1, :] - views["poses"][:, :, :2]  # (E, 2, 2)
        self.distance[k] = np.hypot(gap[..., 0], gap[..., 1])
        if k + 1 < self.chunk and t + 1 < self.cap:
            return False
        self._flush(k + 1)
        return bool(self.exited.all())

    def _flush(self, n: int) -> None:
        seen, robots = self.target_seen[:n], self.robot_seen[:n]
        found = {
            "target": target_lost(seen, robots),
            "robots": robots_lost(seen, robots, 0, self.distance[:n]),
        }
        never = n + 1
        at = {k: np.where(sep.observed, sep.time, never) for k, sep in found.items()}
        first = np.minimum(at["target"], at["robots"])
        new = ~self.exited & (first < never)
        self.time[new] = self.offset + first[new]
        for kind, sep in found.items():
            hit = new & (at[kind] == first)
            self.observed[kind][hit] = True
            self.leaver[kind][hit] = sep.leaver[hit]
        self.exited |= new
        self.offset += n


def run_batch(
    config: EncounterConfig,
    backend: str,
    work: Sequence[tuple[float, float, int]],
    grid: EncounterGrid,
) -> list[dict[str, Any]]:
    """The rows of the encounters `work` ((w1, w2, seed) each) of one configuration, run
    together on `backend`; the same rows as each run alone."""
    from museum_mj.engine.episodes import run_fixed_weights

    sc = config.scenario
    weights = np.array([(w1, w2) for w1, w2, _ in work], dtype=float)
    seeds = [s for _, _, s in work]
    poses = np.stack([encounter_start(sc, s, grid.start_reach) for s in seeds])
    watch = Watch(len(seeds), grid.cap)
    run_fixed_weights(sc, backend, seeds, weights, poses, grid.cap, watch)
    fast = 0 if sc.group == "heterogeneous" else None
    rows = []
    for e, (w1, w2, seed) in enumerate(work):
        row: dict[str, Any] = {
            "grid": grid.name, "version": __version__, "reading": config.reading.name,
            "group": sc.group, "backend": backend, "engine": "compiled",
            "fingerprint": config.fingerprint, "w1": w1, "w2": w2, "seed": seed,
            "cap": grid.cap, "fast_robot": fast,
        }  # fmt: skip
        row["time"] = int(watch.time[e])
        for kind in KINDS:
            row[f"{kind}_observed"] = bool(watch.observed[kind][e])
            row[f"{kind}_leaver"] = int(watch.leaver[kind][e])
        rows.append(row)
    return rows


def row_key(row: dict[str, Any]) -> tuple[Any, ...]:
    """What identifies an encounter: (fingerprint, backend, w1, w2, seed, cap)."""
    return tuple(row[k] for k in ROW_KEYS)


def plan(grid: EncounterGrid, configs: list[EncounterConfig], done: set[tuple[Any, ...]],
         backend: str | None = None) -> list[tuple[EncounterConfig, str, list]]:  # fmt: skip
    """The batches still to run: (configuration, backend, [(w1, w2, seed), ...])."""
    tasks = []
    for c in configs:
        for b in c.reading.backends:
            if backend is not None and b != backend:
                continue
            missing = [(w1, w2, s) for w1, w2 in grid.cells for s in grid.seeds
                       if (c.fingerprint, b, w1, w2, s, grid.cap) not in done]  # fmt: skip
            caps = backend_table.capabilities(b)
            size = min(BATCH[caps.threads], caps.max_batch or BATCH[caps.threads])
            tasks += [(c, b, missing[i : i + size]) for i in range(0, len(missing), size)]
    return tasks


def row_problem(row: Any) -> str | None:
    """What makes a line not an encounter row as `run_batch` writes it, or None."""
    if not isinstance(row, dict):
        return "not a JSON object"
    for key in (*ROW_KEYS, "grid", "version", "reading", "group"):
        if key not in row:
            return f"no {key!r}"
    for key in ("grid", "version", "reading", "group", "backend", "fingerprint"):
        if not isinstance(row[key], str) or not TOKEN.fullmatch(row[key]):
            return f"{key} {show(row[key])} is not a name"
    if not (_number(row["w1"]) and _number(row["w2"])):
        return "w1, w2 must be numbers"
    for key in ("seed", "cap", "time", *(f"{k}_leaver" for k in KINDS)):
        if isinstance(row.get(key), bool) or not isinstance(row.get(key), int):
            return f"{key} must be an integer"
    for kind in KINDS:
        if not isinstance(row.get(f"{kind}_observed"), bool):
            return f"{kind}_observed must be true or false"
        if row[f"{kind}_leaver"] not in (0, 1, BOTH, NONE):
            return f"{kind}_leaver must be 0, 1, {BOTH} or {NONE}"
    if not 0 < row["time"] <= row["cap"]:
        return "time must be in [1, cap]"
    return None


def read_encounter_rows(path: Path) -> list[dict[str, Any]]:
    """Every complete row of an encounter results file (a torn last line left out);
    ConfigError naming the first line that is not an encounter row."""
    rows = []
    if not path.exists():
        return rows
    data = path.read_bytes()
    complete = data[: data.rfind(b"\n") + 1]
    for n, raw in enumerate(complete.splitlines(), 1):
        if not raw.strip():
            continue
        try:
            row = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError):
            raise ConfigError(f"{path} line {n}: not JSON: {raw[:60]!r}") from None
        problem = row_problem(row)
        if problem is not None:
            raise ConfigError(f"{path} line {n}: not an encounter row: {problem}")
        rows.append(row)
    return rows


def check_rows(rows: list[dict[str, Any]], grid: EncounterGrid,
               configs: list[EncounterConfig]) -> None:  # fmt: skip
    """Refuse a folder whose rows are of another grid or version, made under another
    configuration of a (reading, group) of this grid, or doubled."""
    planned = {c.label: c.fingerprint for c in configs}
    seen: set[tuple[Any, ...]] = set()
    for n, row in enumerate(rows, 1):
        if row["grid"] != grid.name or row["version"] != __version__:
            raise ConfigError(
                f"--out: line {n} is of grid {row['grid']!r}, museum_mj {row['version']}, not "
                f"{grid.name!r}, {__version__}; choose another --out"
            )
        fp = planned.get((row["reading"], row["group"]))
        if fp is not None and fp != row["fingerprint"]:
            raise ConfigError(
                f"--out: reading {row['reading']!r} {row['group']} was run with another "
                "configuration (its overrides, the cap or the start reach changed); choose "
                "another --out"
            )
        key = row_key(row)
        if key in seen:
            raise ConfigError(f"--out: line {n} holds an encounter twice; keep one")
        seen.add(key)


def manifest(configs: list[EncounterConfig], grid: EncounterGrid) -> dict[str, Any]:
    """configs.json: per fingerprint its reading, group, overrides and resolved scenario."""
    return {
        c.fingerprint: {
            "reading": c.reading.name,
            "group": c.scenario.group,
            "overrides": c.reading.overrides,
            "cap": grid.cap,
            "start_reach": grid.start_reach,
            "resolved": grids.resolved(c.scenario),
        }  # fmt: skip
        for c in configs
    }


def leaver_name(leaver: int) -> str:
    """A row's leaver as words: "robot 0", "robot 1", "both" or "none"."""
    return {BOTH: "both", NONE: "none"}.get(leaver, f"robot {leaver}")
