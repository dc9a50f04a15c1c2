"""The paper's per-step measures for one episode, as `museum_mj.metrics.EpisodeMetrics.record`.

From which robot observes which target (the readings' `target_seen`): a waste step (some
target observed by two or more robots), the targets observed, the free robots (observing
nothing) and the unneeded robots, R minus the size of a smallest set of robots that still
observes every observed target. The cover is exact: every robot subset is tried, as
bitmasks (R <= `museum_mj.sim.scenario.MAX_ROBOTS` = 10, 1024 subsets), smallest first
found by skipping subsets no smaller than the best so far. All counts are integers, so the
sums agree with the reference exactly.
"""

from __future__ import annotations

from museum_mj.engine._warp import wp


@wp.func
def minimum_cover(
    e: wp.int32, target_seen: wp.array3d(dtype=wp.bool), observers: wp.array2d(dtype=wp.int32)
) -> wp.int32:
    """Size of a smallest set of episode e's robots that observes every observed target (0
    when none is observed), from target_seen (E, R, M); `observers` (E, M) is scratch that
    holds each target's observing robots as a bitmask."""
    n_robots = target_seen.shape[1]
    n_targets = target_seen.shape[2]
    for m in range(n_targets):
        mask = wp.int32(0)
        for r in range(n_robots):
            if target_seen[e, r, m]:
                mask = mask | (wp.int32(1) << wp.int32(r))
        observers[e, m] = mask
    best = wp.int32(n_robots)  # every robot together observes every observed target
    for subset in range(wp.int32(1) << wp.int32(n_robots)):
        size = wp.bit_count(wp.int32(subset))
        if size < best:
            complete = wp.bool(True)
            for m in range(n_targets):
                if observers[e, m] != 0 and (observers[e, m] & wp.int32(subset)) == 0:
                    complete = False
            if complete:
                best = size
    return best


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
    n_targets = target_seen.shape[2]
    observed = wp.int32(0)
    waste = wp.int64(0)
    for m in range(n_targets):
        count = wp.int32(0)
        for r in range(n_robots):
            if target_seen[e, r, m]:
                count += 1
        if count >= 1:
            observed += 1
        if count >= 2:
            waste = wp.int64(1)
    free = wp.int32(0)
    for r in range(n_robots):
        busy = wp.bool(False)
        for m in range(n_targets):
            if target_seen[e, r, m]:
                busy = True
        if not busy:
            free += 1
    waste_steps[e] = waste_steps[e] + waste
    targets_observed_sum[e] = targets_observed_sum[e] + wp.float64(observed)
    free_robots_sum[e] = free_robots_sum[e] + wp.float64(free)
    unneeded = n_robots - minimum_cover(e, target_seen, observers)
    unneeded_robots_sum[e] = unneeded_robots_sum[e] + wp.float64(unneeded)
