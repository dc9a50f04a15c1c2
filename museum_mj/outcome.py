"""What an episode gives back, whichever engine ran it: the per-step `StepView`, the
`EpisodeResult` and its one builder, `episode_result`, the row keys a policy's report
may not overwrite (`reserved_keys`) and the engines' names (`ENGINES`). `museum_mj.episode`
(the reference loop) and `museum_mj.engine.episodes` (the compiled one) both build their
results here. A row's metric values are those of every metric of `museum_mj.metric_table`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from museum_mj import metric_table
from museum_mj.control.policy_values import PolicyError, checked_report
from museum_mj.control.weighting import policy_reports
from museum_mj.metrics import EpisodeMetrics
from museum_mj.sim.scenario import ConfigError, Scenario

ENGINES = ("compiled", "reference")  # what runs the controllers (`museum_mj.episode`)


@dataclass(frozen=True)
class StepView:
    """What an observer (a video, a progress bar) sees after each control step of a batch."""

    step: int
    time: float  # s
    robot_poses: np.ndarray  # (E, R, 3)
    target_positions: np.ndarray  # (E, M, 2)
    weights: np.ndarray  # (E, R) attraction weights in force
    observers: np.ndarray  # (E, M) robots observing each target
    wheel_speeds: np.ndarray  # (E, R, 2) rad/s commanded during the step (saturated)


@dataclass
class EpisodeResult:
    """One episode's outcome; JSON-ready through `summary()`.

    policy_report: what the weight policy reports for the episode (its optional `report()`),
    JSON values only; `summary()` merges them into the row. The learner reports
    `learned_weights` (per robot, {"(robots, targets)": preferred weight} for every visited
    state), `weight_difference_11` (robot 0's minus robot 1's preferred weight in state (1, 1),
    None if either never decided it) and `draw_11` (whether they are equal).
    arrays: the policy's array results (the learner's final `state_action_values`,
    (R, S, S, A)); `weight_trace`: (steps, R) weights in force, when recorded.
    metrics: row key -> value of every metric of `museum_mj.metric_table` (`waste_steps`,
    `waste_time_s`, `mean_targets_observed`, `targets_observed_fraction`, `mean_free_robots`,
    `mean_unneeded_robots`, then any registered one), also read as attributes
    (`result.waste_time_s`).
    """

    mode: str
    backend: str
    engine: str  # "compiled" or "reference" (`ENGINES`): what ran the controllers
    scenario: str
    group: str
    seed: int
    steps: int
    control_dt: float
    metrics: dict[str, int | float] = field(default_factory=dict)
    policy_report: dict[str, Any] = field(default_factory=dict)
    video: str | None = None
    weight_trace: np.ndarray | None = field(default=None, repr=False)  # (steps, R)
    arrays: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def __getattr__(self, name: str) -> int | float:
        """A metric's value by its row key, e.g. `result.mean_free_robots`."""
        values = self.__dict__.get("metrics", {})
        if name in values:
            return values[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def summary(self) -> dict[str, Any]:
        """Everything but the arrays, as plain JSON types, the metrics after `control_dt`;
        the policy's report merged in."""
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name == "metrics":
                out.update(self.metrics)
            elif f.name not in ("weight_trace", "arrays", "policy_report"):
                out[f.name] = getattr(self, f.name)
        return {**out, **self.policy_report}


RESERVED = {
    *(f.name for f in fields(EpisodeResult) if f.name != "metrics"),
    *metric_table.row_keys(),  # the built-in metrics' keys
    *("grid", "variant", "fingerprint", "version"),  # the sweep's row keys
}


def reserved_keys() -> set[str]:
    """The row keys a policy's report may not use: `RESERVED` and the keys of every metric
    in force (a registered one's too)."""
    return RESERVED | set(metric_table.row_keys())


def check_report_keys(policy: object, mode: str, n_episodes: int) -> None:
    """ConfigError if the policy's `report()` would overwrite a row key (RESERVED).

    Called before the first step, so a clash is refused before anything is simulated; a
    report that cannot be made before any step is checked after the episode instead.
    """
    try:
        reports = policy_reports(policy, n_episodes, mode)
    except PolicyError:
        return
    for report in reports:
        _refuse_reserved(report, mode)


def _refuse_reserved(report: dict[str, Any], mode: str) -> None:
    clash = reserved_keys() & set(report)
    if clash:  # a policy's report must not overwrite what identifies the row
        raise ConfigError(f"mode: {mode}.report() uses reserved keys {sorted(clash)}")


def episode_result(
    sc: Scenario,
    mode: str,
    backend: str,
    engine: str,
    seeds: Sequence[int],
    report: dict[str, Any],
    metrics: EpisodeMetrics,
    trace: np.ndarray | None,
    e: int,
    steps: int,
) -> EpisodeResult:
    """The result of episode `e` of a batch run on `backend` (its name) by `engine` with these
    `seeds`, from the metric sums, the policy's report for it and the (steps, E, R) weight
    trace; every engine builds its results here. Counts are ints, the other values floats."""
    _refuse_reserved(report, mode)
    checked_report(report, mode, int(seeds[e]))
    arrays = {k: v for k, v in report.items() if isinstance(v, np.ndarray)}
    values = {k: v for k, v in report.items() if k not in arrays}
    result = EpisodeResult(
        mode=mode,
        backend=backend,
        engine=engine,
        scenario=sc.name,
        group=sc.group,
        seed=int(seeds[e]),
        steps=steps,
        control_dt=sc.control_dt,
        metrics=_metric_values(metrics, e),
        policy_report=values,
        weight_trace=None if trace is None else trace[:, e].copy(),
        arrays=arrays,
    )
    assert all(math.isfinite(v) for v in result.metrics.values())
    return result


def _metric_values(metrics: EpisodeMetrics, e: int) -> dict[str, int | float]:
    """Episode e's row value of every metric `metrics` accumulated, in row order."""
    kinds = {k: kind for m in metrics.table for k, kind in m.row_keys.items()}
    return {
        k: int(v[e]) if kinds[k] == "count" else float(v[e]) for k, v in metrics.values().items()
    }
