"""The paper's measures, per episode, accumulated step by step for a batch.

Each measure is declared once in `museum_mj.metric_table` (row keys, units, how it
accumulates, how the report aggregates it); `EpisodeMetrics` adds up every metric there.

- waste time: control steps (and seconds) during which two or more robots observe the same
  target, i.e. have it within sensing range (the paper's Figure 3);
- targets observed: mean over steps of the number of targets within range of at least one
  robot (Parker's metric A), and that mean as a fraction of all targets;
- free robots: mean over steps of the number of robots with no target within sensing range.
  The paper: "in the learning mode, 0.26 robots are free (no need for tracking) and they can
  search targets in the environment", "large average free robot number means high level
  cooperation": a free robot is one that tracks no target and so searches;
- unneeded robots: mean over steps of the robots not needed to keep the currently observed
  targets observed: robots minus the size of the smallest set of robots that still observes
  all of them (a minimum set cover, solved exactly by `minimum_cover_size`). A robot
  sharing a target that another robot also observes is unneeded but not free, so
  unneeded >= free at every step. (This set-cover figure was once reported as "free
  robots".)
- learned weights (the paper's Figures 4 and 5) come from the learner, see `episode.py`.

Observation is ground truth (the same geometry the sensor uses), computed from readings.
"""

from __future__ import annotations

import numpy as np

from museum_mj import metric_table
from museum_mj.coverage import component_cover, cover_of_sets, free_robots, minimum_cover_size
from museum_mj.sim.sensing import Readings

# The cover's arithmetic lives in museum_mj.coverage (which the metric table reads too); it is
# re-exported here, where it always was
__all__ = [
    "EpisodeMetrics",
    "component_cover",
    "cover_of_sets",
    "free_robots",
    "minimum_cover_size",
]


class EpisodeMetrics:
    """Running sums of the per-step measures of E episodes, one per metric of
    `museum_mj.metric_table` (those in force when the accumulator is made).

    `sums[sum_key]` is each metric's (E,) running sum (int64 for counts, else float64),
    `values()` the row values; both are also attributes (`waste_steps`, `mean_free_robots`,
    ...), as they were before the table.
    """

    def __init__(self, n_episodes: int, n_robots: int, n_targets: int, control_dt: float):
        self.n_robots, self.n_targets, self.control_dt = n_robots, n_targets, control_dt
        self.steps = 0
        self.table = metric_table.metrics()
        self.sums = {
            m.sum_key: np.zeros(n_episodes, dtype=np.int64 if m.integer else np.float64)
            for m in self.table
        }

    def record(self, readings: Readings) -> np.ndarray:
        """Add one step; returns the (E, M) number of robots observing each target."""
        for m in self.table:
            self.sums[m.sum_key] += m.per_step(readings)
        self.steps += 1
        return readings.target_seen.sum(axis=1)

    def values(self) -> dict[str, np.ndarray]:
        """Row key -> (E,) value of every metric, in row order (time means so far)."""
        out: dict[str, np.ndarray] = {}
        for m in self.table:
            out.update(m.finish(self.sums[m.sum_key], self))
        return out

    def __getattr__(self, name: str) -> np.ndarray:
        """A running sum (`waste_steps`, `free_robots_sum`, ...) or a row value
        (`waste_time_s`, `mean_free_robots`, ...) by name."""
        sums = self.__dict__.get("sums")
        if sums is None:
            raise AttributeError(name)
        if name in sums:
            return sums[name]
        for m in self.__dict__["table"]:
            if name in m.row_keys:
                return m.finish(sums[m.sum_key], self)[name]
        raise AttributeError(f"{type(self).__name__!r} has no metric {name!r}")
