"""The paper's per-step measures for one episode, as `museum_mj.metrics.EpisodeMetrics.record`.

From which robot observes which target (the readings' `target_seen`): a waste step (some
target observed by two or more robots), the targets observed, the free robots (observing
nothing) and the unneeded robots, R minus the size of a smallest set of robots that still
observes every observed target.

The cover (`minimum_cover`) is exact and runs the reference's steps
(`museum_mj.metrics.minimum_cover_size`): each robot's observed targets as an int64 bitmask
(R <= `MAX_ROBOTS` = 32, M <= `MAX_TARGETS` = 32, in local arrays of that size); the quick
answers 0, the observing robots when no target is shared, and 1 when one robot observes
every observed target; the robots that observe nothing, repeat another's set or whose set
lies inside another's dropped; the observed targets split into components joined by a
robot; in each component the same depth-first branch and bound (`_component_cover`), the
covers summed. All counts are integers, so the sums agree with the reference exactly.
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.sim.scenario import MAX_ROBOTS, MAX_TARGETS

ROBOT_SLOTS = wp.constant(MAX_ROBOTS)  # local mask arrays, one entry per robot
DEPTH_SLOTS = wp.constant(MAX_TARGETS)  # a branch is shorter than min(robots, targets)


@wp.func
def _options(
    members: wp.array(dtype=wp.int64), n: wp.int32, component: wp.int64, covered: wp.int64
) -> wp.int64:
    """The members (bitmask over member indices) observing the uncovered target of
    `component` with the fewest observers, the lowest such target on ties."""
    best = wp.int64(0)
    fewest = wp.int32(n + 1)
    rest = component & (~covered)
    while rest != wp.int64(0):
        low = rest & (-rest)
        here = wp.int64(0)
        count = wp.int32(0)
        for j in range(n):
            if (members[j] & low) != wp.int64(0):
                here = here | (wp.int64(1) << wp.int64(j))
                count += 1
        if count < fewest:
            fewest = count
            best = here
        rest = rest ^ low
    return best


@wp.func
def _component_cover(
    members: wp.array(dtype=wp.int64), n: wp.int32, component: wp.int64
) -> wp.int32:
    """Smallest number of the n `members` (target bitmasks, none inside another) whose union
    is `component`: the reference's `component_cover`, its stack in local arrays (the
    covered targets and the members still to try, per depth)."""
    widest = wp.int32(1)
    for j in range(n):
        widest = wp.max(widest, wp.int32(wp.bit_count(members[j])))
    best = wp.min(n, wp.int32(wp.bit_count(component)))
    covered = wp.zeros(shape=(DEPTH_SLOTS,), dtype=wp.int64)
    todo = wp.zeros(shape=(DEPTH_SLOTS,), dtype=wp.int64)
    todo[0] = _options(members, n, component, wp.int64(0))
    top = wp.int32(1)
    while top > 0:
        left = todo[top - 1]
        if left == wp.int64(0):
            top -= 1
            continue
        low = left & (-left)
        todo[top - 1] = left ^ low
        union = covered[top - 1] | members[wp.int32(wp.bit_count(low - wp.int64(1)))]
        if union == component:
            best = wp.min(best, top)
        else:
            rest = wp.int32(wp.bit_count(component & (~union)))
            if top + (rest + widest - 1) / widest < best:
                covered[top] = union
                todo[top] = _options(members, n, component, union)
                top += 1
    return best


@wp.func
def minimum_cover(e: wp.int32, target_seen: wp.array3d(dtype=wp.bool)) -> wp.int32:
    """Size of a smallest set of episode e's robots that observes every observed target (0
    when none is observed), from target_seen (E, R, M)."""
    n_robots = target_seen.shape[1]
    sets = wp.zeros(shape=(ROBOT_SLOTS,), dtype=wp.int64)
    shared = bool(False)  # noqa: UP018 (Warp: a variable the loop sets)
    for m in range(target_seen.shape[2]):
        count = wp.int32(0)
        for r in range(n_robots):
            if target_seen[e, r, m]:
                sets[r] = sets[r] | (wp.int64(1) << wp.int64(m))
                count += 1
        if count > 1:
            shared = True
    observed = wp.int64(0)
    observing = wp.int32(0)
    alone = bool(False)  # noqa: UP018 (Warp: a variable the loop sets)
    for r in range(n_robots):
        observed = observed | sets[r]
        if sets[r] != wp.int64(0):
            observing += 1
    for r in range(n_robots):
        if sets[r] == observed:
            alone = True
    if observed == wp.int64(0):
        return 0
    if not shared:
        return observing
    if alone:
        return 1
    kept = wp.zeros(shape=(ROBOT_SLOTS,), dtype=wp.int64)
    n_kept = wp.int32(0)
    for r in range(n_robots):
        a = sets[r]
        keep = a != wp.int64(0)
        for s in range(n_robots):
            b = sets[s]
            if s != r and (a & (~b)) == wp.int64(0) and (a != b or s < r):
                keep = False
        if keep:
            kept[n_kept] = a
            n_kept += 1
    members = wp.zeros(shape=(ROBOT_SLOTS,), dtype=wp.int64)
    total = wp.int32(0)
    remaining = observed
    while remaining != wp.int64(0):
        component = remaining & (-remaining)
        before = wp.int64(0)
        while before != component:  # join every kept robot's set that meets it, to a fixed point
            before = component
            for i in range(n_kept):
                if (kept[i] & component) != wp.int64(0):
                    component = component | kept[i]
        n = wp.int32(0)
        for i in range(n_kept):
            if (kept[i] & component) != wp.int64(0):
                members[n] = kept[i]
                n += 1
        total += _component_cover(members, n, component)
        remaining = remaining & (~component)
    return total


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
    free robots and unneeded robots, from target_seen (E, R, M); `observers` (E, M) receives
    the number of robots observing each target (what the reference's `record` returns)."""
    n_robots = target_seen.shape[1]
    observed = wp.int32(0)
    waste = wp.int64(0)
    for m in range(target_seen.shape[2]):
        count = wp.int32(0)
        for r in range(n_robots):
            if target_seen[e, r, m]:
                count += 1
        observers[e, m] = count
        if count > 0:
            observed += 1
        if count > 1:
            waste = wp.int64(1)
    free = wp.int32(0)
    for r in range(n_robots):
        sees = bool(False)  # noqa: UP018 (Warp: a variable the loop sets)
        for m in range(target_seen.shape[2]):
            if target_seen[e, r, m]:
                sees = True
        if not sees:
            free += 1
    waste_steps[e] = waste_steps[e] + waste
    targets_observed_sum[e] = targets_observed_sum[e] + wp.float64(observed)
    free_robots_sum[e] = free_robots_sum[e] + wp.float64(free)
    unneeded = free  # no target shared: every observing robot is needed (`minimum_cover`)
    if waste != wp.int64(0):
        unneeded = n_robots - minimum_cover(e, target_seen)
    unneeded_robots_sum[e] = unneeded_robots_sum[e] + wp.float64(unneeded)
