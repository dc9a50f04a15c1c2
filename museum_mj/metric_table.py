"""Every per-episode metric, declared once: `METRICS`, and `register_metric` for more.

A `Metric` says everything the code needs about one measure, so that nothing else names it:

- how it accumulates: `per_step(readings)` gives each episode's (E,) contribution of one
  control step (the reference engine, `museum_mj.metrics.EpisodeMetrics.record`, adds it to
  a running sum called `sum_key`), and `finish(total, metrics)` turns the sum into the row
  values (`row_keys`), e.g. a time mean;
- the row keys it writes and what each must hold (`KINDS`, checked by
  `museum_mj.lab.schema` when a folder is read);
- how the report aggregates it (`aggregate`: "mean", a mean over episodes with its 95 %
  Student t interval, and a seed-paired difference between backends), under which display
  name (`label`, `unit`) and with how many digits (`digits` in the tables of all
  configurations, `paired_digits` in the physics section);
- where the paper reports it (`paper`: "Figure 3", "3t3r table", or "" for the measures the
  paper does not give): the physics section pairs the paper's measures and the figures draw
  them beside the paper's values; the rows, the report's tables and csv, the env's infos and
  `run`'s printed summary show every metric;
- whether the compiled engine (`museum_mj.engine`) has a kernel accumulator for it
  (`kernel`: its running sum is `engine.state.Episodes.<sum_key>`).

Rows, the report (tables, csv, physics section, figures), the env's infos and `run`'s
summary all iterate over `metrics()`. The built-in four keep the row keys and values rows
have always had. A metric added at run time by `register_metric` has no kernel: the
reference engine accumulates it, and the compiled engine refuses to run while it is
registered (`check_compiled`), rather than write rows without it.

This module imports NumPy only: the report reads the table without any physics.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from museum_mj.coverage import free_robots, minimum_cover_size
from museum_mj.sim.errors import ConfigError


class Accumulated(Protocol):
    """What a metric's `finish` reads of the accumulator (`museum_mj.metrics.EpisodeMetrics`):
    the steps recorded, the control step [s] and the targets."""

    steps: int
    control_dt: float
    n_targets: int


# What a row key may hold (checked by museum_mj.lab.schema when a folder is read).
KINDS = ("count", "number >= 0", "number >= 0 or null", "number", "number or null")
AGGREGATES = ("mean",)  # how the report aggregates a metric over episodes (see the docstring)
PAPER_PLACES = ("Figure 3", "3t3r table", "")


class StepReadings(Protocol):
    """What a metric reads after each step: `museum_mj.sim.sensing.Readings` (the built-in
    metrics read only `target_seen`)."""

    target_seen: np.ndarray  # (E, R, M) bool: robot r observes target m


@dataclass(frozen=True)
class Metric:
    """One per-episode measure; see the module docstring for each field's use.

    name: the metric's own name (a Python identifier), e.g. "free_robots".
    key: the row key the report aggregates, one of `row_keys`.
    row_keys: row key -> its kind (`KINDS`), in row order.
    label: display name in the report's columns and `run`'s summary, e.g. "free robots".
    unit: the unit of `key`'s values, e.g. "s"; "" for a count (targets, robots).
    per_step: (readings) -> (E,) this step's contribution to the running sum.
    sum_key: the running sum's name (the engine's accumulator, for a metric with a kernel).
    finish: (total (E,), metrics) -> {row key: (E,) values}; `metrics` gives steps,
        n_robots, n_targets and control_dt.
    integer: the running sum is an int64 count (else float64).
    summary: `run`'s printed line for a row (after the label), or None for "key unit".
    note: what the metric means, one sentence in the report's introduction ("" for none).
    """

    name: str
    key: str
    row_keys: dict[str, str]
    label: str
    unit: str
    per_step: Callable[[StepReadings], np.ndarray]
    sum_key: str
    finish: Callable[[np.ndarray, Accumulated], dict[str, np.ndarray]]
    integer: bool = False
    aggregate: str = "mean"
    digits: int = 2
    paired_digits: int = 3
    paper: str = ""
    kernel: bool = False
    summary: Callable[[dict[str, Any]], str] | None = None
    note: str = ""

    def __reduce__(self) -> tuple[Callable[[str], Metric], tuple[str]]:
        """Pickled (and deep-copied) by name: the copy is the metric of that name in the
        process that loads it (its functions need not pickle), e.g. an env's accumulator."""
        return metric, (self.name,)

    def run_line(self, row: dict[str, Any]) -> str:
        """What `python -m museum_mj.run` prints after the label for this row."""
        if self.summary is not None:
            return self.summary(row)
        return f"{row[self.key]:.{self.paired_digits}f} {self.unit}".rstrip()


def time_mean(key: str) -> Callable[[np.ndarray, Accumulated], dict[str, np.ndarray]]:
    """`finish` of a metric whose row value `key` is its sum over steps divided by the steps
    (0 before the first step). It pickles (a partial of a module-level function), so a
    registered metric that uses it can reach the sweep's worker processes (`snapshot`)."""
    return functools.partial(_time_mean, key)


def _time_mean(key: str, total: np.ndarray, m: Accumulated) -> dict[str, np.ndarray]:
    return {key: total / max(m.steps, 1)}


def _observers(readings: StepReadings) -> np.ndarray:
    """(E, M) robots observing each target."""
    return readings.target_seen.sum(axis=1)


def _waste(readings: StepReadings) -> np.ndarray:
    return (_observers(readings) >= 2).any(axis=-1)


def _targets_observed(readings: StepReadings) -> np.ndarray:
    return (_observers(readings) >= 1).sum(axis=-1)


def _free_robots(readings: StepReadings) -> np.ndarray:
    return free_robots(readings.target_seen)


def _unneeded_robots(readings: StepReadings) -> np.ndarray:
    coverage = readings.target_seen
    return coverage.shape[1] - minimum_cover_size(coverage)


def _waste_rows(total: np.ndarray, m: Accumulated) -> dict[str, np.ndarray]:
    return {"waste_steps": total, "waste_time_s": total * m.control_dt}


def _targets_rows(total: np.ndarray, m: Accumulated) -> dict[str, np.ndarray]:
    mean = total / max(m.steps, 1)
    return {"mean_targets_observed": mean, "targets_observed_fraction": mean / m.n_targets}


def _waste_line(s: dict[str, Any]) -> str:
    share = 100 * s["waste_steps"] / s["steps"]
    return f"{s['waste_time_s']:.1f} s ({s['waste_steps']} steps, {share:.1f} %)"


def _targets_line(s: dict[str, Any]) -> str:
    return f"{s['mean_targets_observed']:.3f} ({100 * s['targets_observed_fraction']:.1f} %)"


BUILT_IN = (
    Metric(
        name="waste",
        key="waste_time_s",
        row_keys={"waste_steps": "count", "waste_time_s": "number >= 0"},
        label="waste time",
        unit="s",
        per_step=_waste,
        sum_key="waste_steps",
        finish=_waste_rows,
        integer=True,
        digits=1,
        paired_digits=1,
        paper="Figure 3",
        kernel=True,
        summary=_waste_line,
        note="Waste time: seconds with two or more robots observing one target.",
    ),
    Metric(
        name="targets_observed",
        key="mean_targets_observed",
        row_keys={
            "mean_targets_observed": "number >= 0 or null",
            "targets_observed_fraction": "number >= 0 or null",
        },
        label="targets observed",
        unit="",
        per_step=_targets_observed,
        sum_key="targets_observed_sum",
        finish=_targets_rows,
        paper="3t3r table",
        kernel=True,
        summary=_targets_line,
    ),
    Metric(
        name="free_robots",
        key="mean_free_robots",
        row_keys={"mean_free_robots": "number >= 0 or null"},
        label="free robots",
        unit="",
        per_step=_free_robots,
        sum_key="free_robots_sum",
        finish=time_mean("mean_free_robots"),
        paper="3t3r table",
        kernel=True,
        summary=lambda s: f"{s['mean_free_robots']:.3f}",
        note="Free robots: robots with no target in range (the paper's count).",
    ),
    Metric(
        name="unneeded_robots",
        key="mean_unneeded_robots",
        row_keys={"mean_unneeded_robots": "number >= 0 or null"},
        label="unneeded robots",
        unit="",
        per_step=_unneeded_robots,
        sum_key="unneeded_robots_sum",
        finish=time_mean("mean_unneeded_robots"),
        kernel=True,
        note="Unneeded robots: robots minus the smallest set that keeps every observed target "
        "observed.",
    ),
)
METRICS: list[Metric] = list(BUILT_IN)


def metrics() -> tuple[Metric, ...]:
    """The metrics in force, built-in first, in row order."""
    return tuple(METRICS)


def metric(name: str) -> Metric:
    """The metric called `name` (KeyError if none)."""
    for m in METRICS:
        if m.name == name:
            return m
    raise KeyError(name)


def row_keys() -> dict[str, str]:
    """Every metric's row keys and their kinds, in row order."""
    return {k: kind for m in METRICS for k, kind in m.row_keys.items()}


def paper_metrics() -> tuple[Metric, ...]:
    """The metrics the paper reports (`Metric.paper`)."""
    return tuple(m for m in METRICS if m.paper)


def _check(m: Metric) -> None:
    """ConfigError naming what is wrong with a new metric (a clash, a bad kind, ...)."""
    if not m.name.isidentifier():
        raise ConfigError(f"metric: name must be an identifier, got {m.name!r}")
    if any(m.name == other.name for other in METRICS):
        raise ConfigError(f"metric {m.name}: a metric of that name exists")
    taken = set(row_keys()) | {other.sum_key for other in METRICS}
    clash = taken & {*m.row_keys, m.sum_key}
    if clash:
        raise ConfigError(f"metric {m.name}: keys {sorted(clash)} are taken")
    if m.key not in m.row_keys:
        raise ConfigError(f"metric {m.name}: key {m.key!r} is not one of its row_keys")
    bad = {k: kind for k, kind in m.row_keys.items() if kind not in KINDS}
    if bad:
        raise ConfigError(f"metric {m.name}: row key kinds must be in {list(KINDS)}, got {bad}")
    if m.aggregate not in AGGREGATES:
        raise ConfigError(f"metric {m.name}: aggregate must be in {list(AGGREGATES)}")
    if m.paper not in PAPER_PLACES:
        raise ConfigError(f"metric {m.name}: paper must be in {list(PAPER_PLACES)}")
    if m.kernel:
        raise ConfigError(f"metric {m.name}: a metric registered at run time has no kernel")


def register_metric(m: Metric) -> Metric:
    """Add `m` to the table (after the built-in ones); returns it.

    Its rows come from the reference engine only (`kernel` must be False): the compiled
    engine refuses to run while it is registered (`check_compiled`). Rows written before it
    was registered lack its keys and still read; the report leaves their cells empty.

    Raises:
        ConfigError: a name or key another metric uses, an unknown kind or aggregate.
    """
    _check(m)
    METRICS.append(m)
    return m


def unregister_metric(name: str) -> None:
    """Remove a metric `register_metric` added (the built-in ones stay)."""
    if any(m.name == name for m in BUILT_IN):
        raise ConfigError(f"metric {name}: a built-in metric cannot be removed")
    METRICS[:] = [m for m in METRICS if m.name != name]


def snapshot() -> list[dict[str, Any]]:
    """The metrics registered at run time, field by field, for worker processes (`restore`):
    a sweep's workers start afresh and know only the built-in ones. A metric itself pickles
    by name, so its fields travel instead; its functions travel by reference.

    Raises:
        ConfigError: a registered metric whose functions cannot reach another process
            (a lambda or a local function: define them at module level, or run the sweep
            with --workers 1).
    """
    out = []
    for m in METRICS:
        if m in BUILT_IN:
            continue
        values = {f.name: getattr(m, f.name) for f in dataclasses.fields(m)}
        for field, value in values.items():
            if callable(value) and not _by_reference(value):
                raise ConfigError(
                    f"metric {m.name}: cannot reach the sweep's worker processes ({field} is "
                    f"{value!r}, not a module-level function); define its functions at module "
                    "level, or run with --workers 1"
                )
        out.append(values)
    return out


def _by_reference(f: Callable[..., Any]) -> bool:
    """Whether another process can find `f` by its module and name (a module-level function,
    or a `functools.partial` of one): what its pickle holds."""
    if isinstance(f, functools.partial):
        return _by_reference(f.func)
    found: Any = sys.modules.get(getattr(f, "__module__", None) or "")
    for part in getattr(f, "__qualname__", "<lambda>").split("."):
        found = getattr(found, part, None)
    return found is f


def restore(registered_here: list[dict[str, Any]]) -> None:
    """Register every metric of a `snapshot` not in the table yet (a worker process)."""
    for values in registered_here:
        if all(known.name != values["name"] for known in METRICS):
            register_metric(Metric(**values))


@contextlib.contextmanager
def registered(m: Metric) -> Iterator[Metric]:
    """`register_metric(m)` for the duration of a `with` block."""
    register_metric(m)
    try:
        yield m
    finally:
        unregister_metric(m.name)


def check_compiled() -> None:
    """ConfigError unless the compiled engine accumulates every metric in force.

    The compiled engine's sums live in its kernels (`museum_mj.engine.metrics`), which a
    metric registered at run time has none of; rather than write rows that silently lack a
    metric, it refuses. (Accumulating on the host would need the per-step readings, which
    the twin's block path never brings to the host.)
    """
    missing = [m.name for m in METRICS if not m.kernel]
    if missing:
        raise ConfigError(
            f"engine: the compiled engine has no accumulator for metric {', '.join(missing)}; "
            "run with --engine reference"
        )
