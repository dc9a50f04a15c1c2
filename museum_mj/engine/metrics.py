"""The paper's per-step measures for one episode, as `museum_mj.metrics.EpisodeMetrics.record`.

From which robot observes which target (the readings' `target_seen`): a waste step (some
target observed by two or more robots), the targets observed, the free robots (observing
nothing) and the unneeded robots, R minus the size of a smallest set of robots that still
observes every observed target. All of it comes from one pass over target_seen that forms
each target's observers as a bitmask (R <= `museum_mj.sim.scenario.MAX_ROBOTS` = 10).

The cover is exact, without trying all 2^R subsets: no observed target needs 0; one robot
suffices when the observers of all observed targets share a robot (their AND); otherwise a
smallest cover lies among the subsets of the robots that observe anything (a robot that
observes nothing can be left out of any cover), tried size by size from 2, so the first that
covers is a smallest, and all of those robots together are a cover. All counts are integers,
so the sums agree with the reference exactly.
"""

from __future__ import annotations

from museum_mj.engine._warp import wp


@wp.func
def _observer_masks(
    e: wp.int32, target_seen: wp.array3d(dtype=wp.bool), observers: wp.array2d(dtype=wp.int32)
) -> wp.vec4i:
    """Write each target's observing robots as a bitmask into observers (E, M); returns
    (union of the masks, AND of the non-empty masks (-1 if none), targets observed, targets
    observed by two or more robots)."""
    union = wp.int32(0)
    common = wp.int32(-1)
    observed = wp.int32(0)
    shared = wp.int32(0)
    for m in range(target_seen.shape[2]):
        mask = wp.int32(0)
        for r in range(target_seen.shape[1]):
            if target_seen[e, r, m]:
                mask = mask | (wp.int32(1) << wp.int32(r))
        observers[e, m] = mask
        if mask != 0:
            union = union | mask
            common = common & mask
            observed += 1
            if (mask & (mask - 1)) != 0:  # two or more bits
                shared += 1
    return wp.vec4i(union, common, observed, shared)


@wp.func
def _covers(e: wp.int32, observers: wp.array2d(dtype=wp.int32), subset: wp.int32) -> wp.bool:
    """The robots in `subset` (a bitmask) observe every observed target of episode e."""
    for m in range(observers.shape[1]):
        mask = observers[e, m]
        if mask != 0 and (mask & subset) == 0:
            return False
    return True


@wp.func
def _cover_size(
    e: wp.int32,
    observers: wp.array2d(dtype=wp.int32),
    n_robots: wp.int32,
    union: wp.int32,
    common: wp.int32,
) -> wp.int32:
    """Size of a smallest cover of episode e's observed targets from `_observer_masks`:
    subsets of the union tried size by size from 2 (Gosper's next subset of as many bits),
    the first that covers being a smallest; the union itself covers."""
    if union == 0:
        return 0
    if common != 0:
        return 1
    top = wp.bit_count(union)
    limit = wp.int32(1) << n_robots
    for size in range(2, top):
        subset = (wp.int32(1) << wp.int32(size)) - 1
        while subset < limit:
            if (subset & union) == subset and _covers(e, observers, subset):
                return size
            low = subset & (-subset)
            ripple = subset + low
            subset = (((ripple ^ subset) >> 2) / low) | ripple
    return top


@wp.func
def minimum_cover(
    e: wp.int32, target_seen: wp.array3d(dtype=wp.bool), observers: wp.array2d(dtype=wp.int32)
) -> wp.int32:
    """Size of a smallest set of episode e's robots that observes every observed target (0
    when none is observed), from target_seen (E, R, M); `observers` (E, M) is scratch that
    holds each target's observing robots as a bitmask."""
    masks = _observer_masks(e, target_seen, observers)
    return _cover_size(e, observers, target_seen.shape[1], masks[0], masks[1])


@wp.func
def record_metrics(
    e: wp.int32,
    target_seen: wp.array3d(dtype=wp.bool),
    observers: wp.array2d(dtype=wp.int32),
    waste_steps: wp.array(dtype=wp.int64),
    targets_observed_sum: wp.array(dtype=wp.float64),
    free_robots_sum: wp.array(dtype=wp.float64),
    unneeded_robots_sum: wp.array(dtype=wp.float64),
):
    """Add one step of episode e to its running sums (E,): waste steps, targets observed,
    free robots and unneeded robots, from target_seen (E, R, M); `observers` as in
    `minimum_cover`."""
    n_robots = target_seen.shape[1]
    masks = _observer_masks(e, target_seen, observers)
    waste = wp.int64(0)
    if masks[3] > 0:
        waste = wp.int64(1)
    free = n_robots - wp.bit_count(masks[0])
    waste_steps[e] = waste_steps[e] + waste
    targets_observed_sum[e] = targets_observed_sum[e] + wp.float64(masks[2])
    free_robots_sum[e] = free_robots_sum[e] + wp.float64(free)
    unneeded = n_robots - _cover_size(e, observers, n_robots, masks[0], masks[1])
    unneeded_robots_sum[e] = unneeded_robots_sum[e] + wp.float64(unneeded)
