"""Who covers what: the exact minimum set cover of the observed targets and the free robots,
from a step's coverage (E, R, M) bool (robot r observes target m). The arithmetic of the
unneeded-robot and free-robot measures (`museum_mj.metric_table`), the same algorithm as the
compiled engine's (`museum_mj.engine.metrics`)."""

from __future__ import annotations

import numpy as np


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
