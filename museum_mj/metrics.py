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
from museum_mj.sim.sensing import Readings


def minimum_cover_size(coverage: np.ndarray) -> np.ndarray:
    """Smallest number of robots that observe every observed target, exactly.

    The compiled engine runs the same steps (`museum_mj.engine.metrics.minimum_cover`):

    1. each robot's observed targets as a bitmask; none observed: 0; one robot observing
       every observed target: 1; no target observed by two robots: the observing robots;
    2. drop the robots that observe nothing, keep one of the robots with the same set and
       drop a robot whose set lies inside another's (some smallest cover avoids them);
    3. split the observed targets into components, targets joined by a robot observing both
       (no robot serves two components, so the cover is the sum of the components' covers);
    4. in each component, a depth-first branch and bound (`component_cover`).

    Exact for any team up to `museum_mj.sim.scenario.MAX_ROBOTS` robots and `MAX_TARGETS`
    targets (masks in int64). An exact set cover is NP-hard, so step 4 is exponential in the
    worst case, but in the museum a component is the few targets and robots within sensing
    range of each other. Measured: 32 robots and 32 targets placed at random in the 4 m
    square take about 0.4 ms per episode-step here and 26 us in the compiled engine (a
    fifth of its 32 + 32 step); a ring of 32 targets with a robot between each pair, where
    nothing reduces (cover 16), 4 ms here and under 1 ms compiled; dense random coverage
    (each pair observed with probability 0.2, no geometry) 7 ms here and 0.3 ms compiled.

    Args:
        coverage: (E, R, M) bool, robot r observes target m.
    Returns:
        (E,) int64; 0 when no target is observed.
    """
    seen = np.asarray(coverage, dtype=bool)
    bits = np.int64(1) << np.arange(seen.shape[2], dtype=np.int64)
    sets = seen.astype(np.int64) @ bits  # (E, R) each robot's targets
    observed = np.bitwise_or.reduce(sets, axis=1)
    single = (seen.sum(axis=1) <= 1).all(axis=1)
    out = np.where(single, (sets != 0).sum(axis=1), np.where(observed == 0, 0, 1))
    search = ~single & (observed != 0) & ~(sets == observed[:, None]).any(axis=1)
    for e in np.flatnonzero(search):
        out[e] = cover_of_sets(sets[e].tolist())
    return out.astype(np.int64)


def cover_of_sets(sets: list[int]) -> int:
    """Steps 2-4 of `minimum_cover_size` for one step: `sets[r]` is robot r's observed
    targets as a bitmask (bit m for target m)."""
    kept = [
        a
        for r, a in enumerate(sets)
        if a and not any((a & ~b) == 0 and (a != b or s < r) for s, b in enumerate(sets) if s != r)
    ]
    total = 0
    remaining = 0
    for a in kept:
        remaining |= a
    while remaining:
        component = remaining & -remaining
        grown = True
        while grown:
            joined = [a for a in kept if a & component and a & ~component]
            grown = bool(joined)
            for a in joined:
                component |= a
        total += component_cover([a for a in kept if a & component], component)
        remaining &= ~component
    return total


def component_cover(members: list[int], component: int) -> int:
    """Smallest number of `members` (target bitmasks, none inside another) whose union is
    `component`, by depth-first branch and bound.

    The bound starts at min(n, t) for n members and t targets (all members; one member per
    target). At each depth the uncovered target with the fewest observers (the lowest
    such target on ties) must be observed by one of them: each is tried in turn (lowest
    index first). A branch of size k is cut when k plus a lower bound on the rest,
    ceil(uncovered targets / largest member), cannot beat the best cover found.
    """
    widest = max(a.bit_count() for a in members)
    best = min(len(members), component.bit_count())

    def options(covered: int) -> list[int]:
        """The members observing the uncovered target with the fewest observers."""
        choices: list[int] = []
        rest = component & ~covered
        while rest:
            low = rest & -rest
            here = [j for j, a in enumerate(members) if a & low]
            if not choices or len(here) < len(choices):
                choices = here
            rest ^= low
        return choices

    stack = [(0, options(0))]  # (covered targets, members still to try) per depth
    while stack:
        covered, todo = stack[-1]
        if not todo:
            stack.pop()
            continue
        union = covered | members[todo.pop(0)]
        size = len(stack)
        if union == component:
            best = min(best, size)
        elif size + -(-(component & ~union).bit_count() // widest) < best:
            stack.append((union, options(union)))
    return best


def free_robots(coverage: np.ndarray) -> np.ndarray:
    """(E,) int: robots that observe no target, from (E, R, M) bool coverage."""
    return (~coverage.any(axis=-1)).sum(axis=-1)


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
