"""What an episode gives back, whichever engine ran it: the per-step `StepView`, the
`EpisodeResult` and its one builder, `episode_result`, and the row keys a policy's report
may not overwrite (`RESERVED`). `museum_mj.episode` (the reference loop) and
`museum_mj.engine.episodes` (the compiled one) both build their results here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from museum_mj.control.policy_values import PolicyError, checked_report
from museum_mj.control.weighting import policy_reports
from museum_mj.metrics import EpisodeMetrics
from museum_mj.sim.scenario import ConfigError, Scenario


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
    mean_free_robots: time-mean number of robots with no target in range (the paper's "free
    (no need for tracking)"); mean_unneeded_robots: time-mean number of robots outside a
    smallest set that observes every observed target (see `museum_mj.metrics`).
    """

    mode: str
    backend: str
    engine: str  # "compiled" or "reference" (`ENGINES`): what ran the controllers
    scenario: str
    group: str
    seed: int
    steps: int
    control_dt: float
    waste_steps: int
    waste_time_s: float
    mean_targets_observed: float
    targets_observed_fraction: float
    mean_free_robots: float
    mean_unneeded_robots: float
    policy_report: dict[str, Any] = field(default_factory=dict)
    video: str | None = None
    weight_trace: np.ndarray | None = field(default=None, repr=False)  # (steps, R)
    arrays: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def summary(self) -> dict[str, Any]:
        """Everything but the arrays, as plain JSON types; the policy's report merged in."""
        out = {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name not in ("weight_trace", "arrays", "policy_report")
        }
        return {**out, **self.policy_report}


RESERVED = {
    *(f.name for f in fields(EpisodeResult)),
    *("grid", "variant", "fingerprint", "version"),  # the sweep's row keys
}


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
    clash = RESERVED & set(report)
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
    trace; every engine builds its results here."""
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
        waste_steps=int(metrics.waste_steps[e]),
        waste_time_s=float(metrics.waste_time_s[e]),
        mean_targets_observed=float(metrics.mean_targets_observed[e]),
        targets_observed_fraction=float(metrics.targets_observed_fraction[e]),
        mean_free_robots=float(metrics.mean_free_robots[e]),
        mean_unneeded_robots=float(metrics.mean_unneeded_robots[e]),
        policy_report=values,
        weight_trace=None if trace is None else trace[:, e].copy(),
        arrays=arrays,
    )
    assert all(
        math.isfinite(v)
        for v in (result.waste_time_s, result.mean_free_robots, result.mean_unneeded_robots)
    )
    return result
