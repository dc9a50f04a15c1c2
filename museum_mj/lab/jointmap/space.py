"""The joint map of the readings: every continuous open choice varied together, not one at a time.

The sensitivity grid (`experiments/sensitivity.toml`) moves one choice at a time around the
default reading, so it cannot see choices that act together: the attraction profile decides
C1 while the separation of a shared target's pair, which the repulsion, the drive's saturation
and the target speed shape, decides C2 and C3. The joint map draws readings from the whole
space `SPACE` with a global design, runs the paper's grid under each, and gives per claim
statistic the global sensitivity indices and the region of the space where the claim holds
(`museum_mj.lab.jointmap.report`).

    python -m museum_mj.lab.jointmap design --out experiments/jointmap.toml [--n 128] [--seed 0]
    python -m museum_mj.sweep experiments/jointmap.toml
    python -m museum_mj.lab.jointmap report experiments/results/jointmap

Designs and indices come from SALib (`pip install '.[study]'`), imported only here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.lab.grid import configurations, load_grid, to_toml
from museum_mj.sim.scenario import ConfigError, Scenario

METHODS = ("morris", "sobol")
MORRIS_LEVELS = 4  # p = 4 levels, step 2/3 of the range: Morris' and Campolongo's usual choice
DIGITS = 6  # decimals of a value in the grid file (Morris' levels are thirds of a range)
MIN_READINGS = 128  # the floor
MAX_READINGS = 10_000
SENSING_RANGE = Scenario.__dataclass_fields__["sensing_range"].default  # m, 0.5


@dataclass(frozen=True)
class Choice:
    """One continuous open choice of the joint map: a scenario override `key`
    ("section.field") drawn uniformly in [low, high] (in `unit`)."""

    key: str
    low: float
    high: float
    unit: str
    why: str

    @property
    def section(self) -> str:
        return self.key.split(".")[0]

    @property
    def field(self) -> str:
        return self.key.split(".")[1]


SPACE = (
    Choice(
        "apf.target_fade",
        0.25,
        SENSING_RANGE,
        "m",
        "where the attraction starts to fade: from the end of the hold zone (target_hold "
        "0.25 m, the shortest fade Scenario accepts) to the sensing range (flat to the edge, "
        "A-CMOMMT, the default; written as no override)",
    ),
    Choice(
        "apf.robot_repulsion_range",
        0.30,
        SENSING_RANGE,
        "m",
        "how far another robot repels: from 0.10 m beyond full repulsion (0.20 m) to the "
        "sensing range (the default), the farthest a robot is seen",
    ),
    Choice(
        "apf.robot_repulsion_gain",
        0.5,
        2.0,
        "",
        "robot repulsion against the unit attraction: half to twice the default 1.0",
    ),
    Choice(
        "drive.force_saturation",
        1.0,
        2.0,
        "",
        "|F| of full speed: the old 1.0 (weights 1.0 and 1.5 equally fast on the plateau) "
        "to 2.0, beyond the largest weighted pull (the default 1.5 equals it)",
    ),
    Choice(
        "all_adjust.decrease_ratio",
        0.5,
        0.99,
        "",
        "the AWDR (paper 0.95), over the sensitivity grid's range 0.5 .. 0.99",
    ),
    Choice(
        "targets.speed",
        0.05,
        0.20,
        "m/s",
        "half to twice the default 0.10 m/s, below the robots' 0.30 m/s top speed",
    ),
)
KEYS = tuple(c.key for c in SPACE)


def problem(space: tuple[Choice, ...] = SPACE) -> dict[str, Any]:
    """The space as SALib's problem dictionary."""
    return {
        "num_vars": len(space),
        "names": [c.key for c in space],
        "bounds": [[c.low, c.high] for c in space],
    }


def morris_trajectories(n: int, space: tuple[Choice, ...] = SPACE) -> int:
    """Trajectories r of a Morris design with at least n readings: r (D + 1) >= n."""
    return math.ceil(n / (len(space) + 1))


def sobol_base(n: int, space: tuple[Choice, ...] = SPACE) -> int:
    """Base samples N (a power of 2) of a Saltelli design with at least n readings:
    N (D + 2) >= n (first-order and total indices, no second order)."""
    return 2 ** math.ceil(math.log2(math.ceil(n / (len(space) + 2))))


def design(method: str = "morris", n: int = MIN_READINGS, seed: int = 0) -> list[dict[str, float]]:
    """At least `n` readings of the space, each {key: value}, in the design's order.

    Morris (the default): r = ceil(n / (D + 1)) one-at-a-time trajectories on 4 levels
    (D = 6: r = 19, 133 readings). It is the screening design for this budget: every
    trajectory gives one elementary effect per choice, so 19 effects per choice rank the six
    choices (mu*) and flag interactions (sigma), and its level grid keeps the readings on
    values one can name. Sobol' (Saltelli, first-order and total indices) needs N (D + 2)
    readings with N a power of 2 (N = 16: 128); its indices at N = 16 carry bootstrap
    intervals as wide as the indices themselves, so it pays only from about N = 64 (512
    readings, four times the run).

    A Morris design's trajectories are drawn one at a time (SALib, seeds from `seed`) and a
    trajectory that would repeat a reading already drawn is redrawn: a sweep runs each
    configuration once (repeated fingerprints are refused), and each elementary effect
    still comes from one trajectory of its own. Deterministic for a seed.

    Raises:
        ConfigError: an unknown method or n outside [1, MAX_READINGS].
    """
    if method not in METHODS:
        raise ConfigError(f"method: must be one of {list(METHODS)}, got {method!r}")
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_READINGS:
        raise ConfigError(f"n: must be an integer in [1, {MAX_READINGS}], got {n!r}")
    if method == "morris":
        x = _morris(morris_trajectories(n), seed)
    else:
        from SALib.sample import sobol

        x = sobol.sample(problem(), sobol_base(n), calc_second_order=False, seed=seed)
    x = np.round(x, DIGITS)
    return [{k: float(v) for k, v in zip(KEYS, point, strict=True)} for point in x]


def _morris(r: int, seed: int) -> np.ndarray:
    from SALib.sample import morris

    rng = np.random.default_rng(seed)
    seen: set[tuple[float, ...]] = set()
    parts = []
    for _ in range(1000 * r):
        t = morris.sample(problem(), 1, num_levels=MORRIS_LEVELS, seed=int(rng.integers(2**32)))
        points = {tuple(p) for p in np.round(t, DIGITS)}
        if len(points) == len(t) and not points & seen:
            seen |= points
            parts.append(t)
            if len(parts) == r:
                return np.vstack(parts)
    raise ConfigError(f"morris: could not draw {r} trajectories that share no reading")


def overrides(reading: dict[str, float]) -> dict[str, dict[str, float]]:
    """A reading as nested scenario overrides; a fade at the sensing range is left out (the
    default None, flat to the edge), since both resolve to the same museum."""
    out: dict[str, dict[str, float]] = {}
    for c in SPACE:
        value = reading[c.key]
        if c.key == "apf.target_fade" and value >= SENSING_RANGE:
            continue
        out.setdefault(c.section, {})[c.field] = value
    return out


REFERENCE = "default"  # the default reading, run beside the design as its reference


def variant_name(i: int) -> str:
    """The grid's name of reading i, in the design's order (the report relies on it)."""
    return f"r{i:03d}"


def reading_index(variant: str) -> int | None:
    """i for the variant of reading i (`variant_name`), None for any other variant."""
    digits = variant[1:]
    return int(digits) if variant[:1] == "r" and digits.isdigit() else None


def write_grid(
    path: Path,
    readings: list[dict[str, float]],
    episodes: int = 40,
    steps: int = 20000,
    header: str = "",
) -> int:
    """Write the sweep grid of the joint map and check it loads; returns its configurations.

    The grid: name "jointmap", 1t2r and 3t3r, both groups, the paper's three modes on the
    kinematic twin (compiled engine), `episodes` seeds from 0 and `steps` control steps, one
    variant `r000`, `r001`, ... per reading in the design's order, and the variant `default`
    (no overrides): the reference the joint map's report sets beside the readings, and the
    variant `python -m museum_mj.report` gives its full verdicts and figures to (without it,
    that report draws every variant's figures, four per reading). `header` (lines
    without '#') opens the file as a comment. Written atomically; then read back with
    `museum_mj.lab.grid.load_grid` and resolved (every configuration must be distinct).

    Raises:
        ConfigError: the grid does not load or two readings give one configuration (the
            file is removed again).
    """
    table: dict[str, Any] = {
        "name": "jointmap",
        "scenarios": ["1t2r", "3t3r"],
        "groups": ["homogeneous", "heterogeneous"],
        "modes": ["apf", "all-adjust", "learning"],
        "backends": ["kinematic"],
        "engine": "compiled",
        "episodes": episodes,
        "first_seed": 0,
        "steps": steps,
        "variants": {
            REFERENCE: {},
            **{variant_name(i): overrides(r) for i, r in enumerate(readings)},
        },
    }
    comment = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    write_atomic(path, comment + to_toml(table))
    try:
        grid = load_grid(path)
        return len(configurations(grid, grid.steps))
    except ConfigError:
        path.unlink(missing_ok=True)
        raise


def header_text(
    command: str, method: str, seed: int, readings: int, episodes: int, steps: int
) -> str:
    """The grid file's opening comment: what made it, what it holds, how to run it."""
    lines = [
        "The joint map of the readings (issue 15, part 5): the continuous open choices drawn",
        f"together, a {method} design of {readings} readings (seed {seed}), one variant each",
        "(and the default reading beside them),",
        f"{episodes} episodes x {steps} steps of 1t2r and 3t3r, both groups, the three "
        "controllers, on the twin.",
        f"Made by:  {command}",
        "Run:      python -m museum_mj.sweep experiments/jointmap.toml",
        "Report:   python -m museum_mj.lab.jointmap report experiments/results/jointmap",
        "Do not edit the variants by hand: the report reads the design from their order;",
        "'default' (no overrides) is the reference reading, outside the design.",
        "The space (uniform in each range; a fade at 0.5 m is the default, flat to the edge):",
    ]
    lines += [f"  {c.key} in [{c.low:g}, {c.high:g}] {c.unit}".rstrip() for c in SPACE]
    return "\n".join(lines)
