"""The APF vector of one robot from its readings, as `museum_mj.control.apf.apf_forces`.

The profiles are `np.interp` over the same knots, evaluated the way NumPy does: on the
segment whose left knot is the last one <= d, the left knot's value at the knot itself,
otherwise slope * (d - left knot) + left value with slope = (right - left value) / (right -
left knot); the last value at and beyond the last knot, the first below the first. Each
object pulls (or pushes) along its unit direction, magnitude / max(d, 1e-9) times its
reading, and each part sums its objects in slot order from zero.

A robot or wall beyond its repulsion's reach adds a zero of either sign to a sum that starts
at +0 and so never is -0: leaving it out changes nothing, and where the square of its
reading alone shows it is beyond (`engine.geometry.beyond`) its `hypot` is not computed.
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.geometry import beyond, hypot
from museum_mj.sim.params import APFParams


@wp.struct
class APFKnots:
    """The APF profiles' knots (m) and gains (dimensionless) of `params.APFParams`, with the
    sensing range; the attraction fades from `target_fade` only if it is below the range."""

    sensing_range: wp.float64
    target_too_close: wp.float64
    target_hold: wp.float64
    target_fade: wp.float64
    robot_full: wp.float64
    robot_reach: wp.float64
    robot_gain: wp.float64
    wall_full: wp.float64
    wall_reach: wp.float64
    wall_gain: wp.float64


def apf_knots(p: APFParams, sensing_range: float) -> APFKnots:
    """The knots of a scenario's resolved `APFParams` (no None left) and sensing range [m]."""
    k = APFKnots()
    k.sensing_range = float(sensing_range)
    k.target_too_close = float(p.target_too_close)
    k.target_hold = float(p.target_hold)
    k.target_fade = float(p.target_fade)
    k.robot_full = float(p.robot_repulsion_full)
    k.robot_reach = float(p.robot_repulsion_range)
    k.robot_gain = float(p.robot_repulsion_gain)
    k.wall_full = float(p.wall_repulsion_full)
    k.wall_reach = float(p.wall_repulsion_range)
    k.wall_gain = float(p.wall_repulsion_gain)
    return k


@wp.func
def interp_segment(
    d: wp.float64, x0: wp.float64, x1: wp.float64, y0: wp.float64, y1: wp.float64
) -> wp.float64:
    """`np.interp` on the segment (x0, y0)-(x1, y1) for x0 <= d < x1 (x0 < x1)."""
    if d == x0:
        return y0
    slope = (y1 - y0) / (x1 - x0)
    return slope * (d - x0) + y0


@wp.func
def target_attraction(d: wp.float64, k: APFKnots) -> wp.float64:
    """Signed attraction magnitude (dimensionless) at distance d [m]; negative repels."""
    one = wp.float64(1.0)
    zero = wp.float64(0.0)
    fades = k.target_fade < k.sensing_range
    if d >= k.sensing_range:
        if fades:
            return zero
        return one
    if fades and d >= k.target_fade:
        return interp_segment(d, k.target_fade, k.sensing_range, one, zero)
    if d >= k.target_hold:
        return one  # the plateau: slope 0, so slope * (d - hold) + 1 is exactly 1
    if d >= k.target_too_close:
        return interp_segment(d, k.target_too_close, k.target_hold, zero, one)
    if d >= zero:
        return interp_segment(d, zero, k.target_too_close, -one, zero)
    return -one


@wp.func
def repulsion(d: wp.float64, full: wp.float64, reach: wp.float64, gain: wp.float64) -> wp.float64:
    """Repulsion magnitude (>= 0): `gain` up to `full` m, linearly to 0 at `reach` m."""
    if d < full:
        return gain
    if d >= reach:
        return wp.float64(0.0)
    return interp_segment(d, full, reach, gain, wp.float64(0.0))


@wp.func
def along(x: wp.float64, y: wp.float64, d: wp.float64, magnitude: wp.float64) -> wp.vec2d:
    """The reading (x, y) [m] at distance d [m] scaled to `magnitude` (dimensionless)."""
    f = magnitude / wp.max(d, wp.float64(1e-9))
    return wp.vec2d(x * f, y * f)


@wp.func
def repulsion_sum(
    e: wp.int32,
    r: wp.int32,
    xy: wp.array4d(dtype=wp.float64),
    seen: wp.array3d(dtype=wp.bool),
    full: wp.float64,
    reach: wp.float64,
    gain: wp.float64,
) -> wp.vec2d:
    """The summed repulsion on robot r of episode e from the sensed objects (robots or wall
    points) at `xy` (E, R, N, 2), in its frame: full at `full` m and nearer, zero from `reach`
    m (objects beyond it are skipped without a hypot), scaled by `gain`."""
    total = wp.vec2d(wp.float64(0.0), wp.float64(0.0))
    for j in range(seen.shape[2]):
        if seen[e, r, j]:
            x = xy[e, r, j, 0]
            y = xy[e, r, j, 1]
            if beyond(x, y, reach):
                continue
            d = hypot(x, y)
            total += along(x, y, d, -repulsion(d, full, reach, gain))
    return total


@wp.func
def apf_robot(
    e: wp.int32,
    r: wp.int32,
    target_xy: wp.array4d(dtype=wp.float64),
    target_seen: wp.array3d(dtype=wp.bool),
    robot_xy: wp.array4d(dtype=wp.float64),
    robot_seen: wp.array3d(dtype=wp.bool),
    wall_xy: wp.array4d(dtype=wp.float64),
    wall_seen: wp.array3d(dtype=wp.bool),
    weights: wp.array3d(dtype=wp.float64),
    k: APFKnots,
) -> tuple[wp.vec2d, wp.vec2d, wp.vec2d]:
    """(attraction, robot repulsion, wall repulsion) of robot r of episode e, each a vector in
    its frame (dimensionless), from the readings `sense_robot` writes.

    weights: (E, R, M) attraction weight on each target (a per-robot weight repeated M times).
    """
    attraction = wp.vec2d(wp.float64(0.0), wp.float64(0.0))
    for m in range(target_seen.shape[2]):
        if target_seen[e, r, m]:
            x = target_xy[e, r, m, 0]
            y = target_xy[e, r, m, 1]
            d = hypot(x, y)
            attraction += along(x, y, d, target_attraction(d, k) * weights[e, r, m])
    robots = repulsion_sum(e, r, robot_xy, robot_seen, k.robot_full, k.robot_reach,
                           k.robot_gain)  # fmt: skip
    walls = repulsion_sum(e, r, wall_xy, wall_seen, k.wall_full, k.wall_reach, k.wall_gain)
    return attraction, robots, walls
