"""Planar geometry for one robot, as Warp functions in float64: distances, frames, walls.

Bit-equality with the NumPy reference is the point of each function's arithmetic order:

- `hypot` is glibc's algorithm (glibc 2.35 and later, without FMA), which NumPy's `np.hypot`
  calls; `sqrt(dx * dx + dy * dy)` differs from it in the last bit for about one input pair
  in six, which would move the sensing-range boundary. Inputs are finite.
- `within` and `beyond` decide `hypot(x, y) <= limit` and `hypot(x, y) >= limit` as those
  comparisons would, computing `hypot` only within a relative band of 1e-9 around limit^2:
  x * x + y * y and `hypot` are both within a few ulp of the true square and length, so
  outside that band the square alone gives the same answer, at a fraction of the cost.
- `rotate_into` is `museum_mj.sim.sensing._rotate_into` for one offset.
- `nearest_on_segment` treats axis-parallel segments by clamping the free coordinate, so the
  four faces of the square museum give exactly `museum_mj.sim.sensing.wall_points` (the
  robot's own coordinate on the wall) for any robot inside it; other segments project.
"""

from __future__ import annotations

import numpy as np

from museum_mj.engine._warp import wp

# glibc's sysdeps/ieee754/dbl-64/e_hypot.c: scaling thresholds and the ratio beyond which
# the smaller leg no longer changes the result
_SCALE = 2.0**-600
_LARGE = 2.0**511
_TINY = 2.0**-459
_EPS = 2.0**-54
# The band around limit^2 in which `within` and `beyond` ask `hypot`; formed in Python, since
# arithmetic on literals inside a Warp function is float32
_BELOW = 1.0 - 1e-9
_ABOVE = 1.0 + 1e-9


@wp.func
def _hypot_kernel(ax: wp.float64, ay: wp.float64) -> wp.float64:
    """One Newton-like correction of sqrt(ax^2 + ay^2), ax >= ay > 0 (glibc, no FMA)."""
    two = wp.float64(2.0)
    h = wp.sqrt(ax * ax + ay * ay)
    delta = wp.float64(0.0)
    t1 = wp.float64(0.0)
    t2 = wp.float64(0.0)
    if h <= two * ay:
        delta = h - ay
        t1 = ax * (two * delta - ax)
        t2 = (delta - two * (ax - ay)) * delta
    else:
        delta = h - ax
        t1 = two * delta * (ax - two * ay)
        t2 = (wp.float64(4.0) * delta - ay) * ay + delta * delta
    return h - (t1 + t2) / (two * h)


@wp.func
def _hypot_scaled(ax: wp.float64, ay: wp.float64) -> wp.float64:
    """`hypot` of ax >= ay >= 0 where a square could overflow or lose the smaller leg to
    underflow (glibc scales them by 2^-600 or 2^600 first)."""
    eps = wp.float64(_EPS)
    scale = wp.float64(_SCALE)
    if ax > wp.float64(_LARGE):
        if ay <= ax * eps:
            return ax + ay
        return _hypot_kernel(ax * scale, ay * scale) / scale
    if ax >= ay / eps:
        return ax + ay
    return _hypot_kernel(ax / scale, ay / scale) * scale


@wp.func
def hypot(x: wp.float64, y: wp.float64) -> wp.float64:
    """sqrt(x^2 + y^2) exactly as glibc's `hypot` (NumPy's `np.hypot`), for finite x, y."""
    ax = wp.max(wp.abs(x), wp.abs(y))
    ay = wp.min(wp.abs(x), wp.abs(y))
    if ax > wp.float64(_LARGE) or ay < wp.float64(_TINY):
        return _hypot_scaled(ax, ay)
    if ay <= ax * wp.float64(_EPS):
        return ax + ay
    return _hypot_kernel(ax, ay)


@wp.func
def within(x: wp.float64, y: wp.float64, limit: wp.float64) -> wp.bool:
    """hypot(x, y) <= limit (m), the square deciding outside the band (module docstring)."""
    if limit < wp.float64(0.0):
        return False
    square = x * x + y * y
    reach = limit * limit
    if square < reach * wp.float64(_BELOW):
        return True
    if square > reach * wp.float64(_ABOVE):
        return False
    return hypot(x, y) <= limit


@wp.func
def beyond(x: wp.float64, y: wp.float64, limit: wp.float64) -> wp.bool:
    """True only where hypot(x, y) >= limit (m) surely: the square is above the band
    (module docstring); False may still be beyond, right at the limit."""
    return limit >= wp.float64(0.0) and x * x + y * y > limit * limit * wp.float64(_ABOVE)


@wp.func
def rotate_into(
    dx: wp.float64, dy: wp.float64, c: wp.float64, s: wp.float64
) -> tuple[wp.float64, wp.float64]:
    """A world-frame offset (dx, dy) [m] in the frame of a robot with cos/sin of its yaw
    (c, s): (forward, left) [m]."""
    return c * dx + s * dy, c * dy - s * dx


@wp.func
def nearest_on_segment(
    px: wp.float64,
    py: wp.float64,
    x0: wp.float64,
    y0: wp.float64,
    x1: wp.float64,
    y1: wp.float64,
) -> tuple[wp.float64, wp.float64]:
    """The point of the segment (x0, y0)-(x1, y1) nearest to (px, py), all in m."""
    if y0 == y1:  # parallel to x (or a single point): exact for the museum's faces
        return wp.clamp(px, wp.min(x0, x1), wp.max(x0, x1)), y0
    if x0 == x1:
        return x0, wp.clamp(py, wp.min(y0, y1), wp.max(y0, y1))
    ex = x1 - x0
    ey = y1 - y0
    t = ((px - x0) * ex + (py - y0) * ey) / (ex * ex + ey * ey)
    t = wp.clamp(t, wp.float64(0.0), wp.float64(1.0))
    return x0 + t * ex, y0 + t * ey


@wp.func
def _clip(
    p: wp.float64, q: wp.float64, hit: wp.bool, enter: wp.float64, leave: wp.float64
) -> tuple[wp.bool, wp.float64, wp.float64]:
    """One Liang-Barsky boundary: p the segment's rate towards it, q the room before it."""
    if p == wp.float64(0.0):
        if q <= wp.float64(0.0):
            return False, enter, leave
        return hit, enter, leave
    t = q / p
    if p < wp.float64(0.0):
        return hit, wp.max(enter, t), leave
    return hit, enter, wp.min(leave, t)


@wp.func
def blocked(
    ax: wp.float64,
    ay: wp.float64,
    bx: wp.float64,
    by: wp.float64,
    frames: wp.array2d(dtype=wp.float64),
) -> wp.bool:
    """The segment a-b [m] passes through the inside of an obstacle of `frames` (P, 7: centre
    x, y, half length, half width [m], yaw [rad], its cos and sin), as
    `museum_mj.sim.arena.blocked_by`: Liang-Barsky in each rectangle's frame."""
    for k in range(frames.shape[0]):
        c = frames[k, 5]
        s = frames[k, 6]
        dax = ax - frames[k, 0]
        day = ay - frames[k, 1]
        dbx = bx - frames[k, 0]
        dby = by - frames[k, 1]
        l0x = c * dax + s * day
        l0y = c * day - s * dax
        l1x = c * dbx + s * dby
        l1y = c * dby - s * dbx
        hit = wp.bool(True)
        enter = wp.float64(0.0)
        leave = wp.float64(1.0)
        dx = l1x - l0x
        hit, enter, leave = _clip(-dx, l0x + frames[k, 2], hit, enter, leave)
        hit, enter, leave = _clip(dx, frames[k, 2] - l0x, hit, enter, leave)
        dy = l1y - l0y
        hit, enter, leave = _clip(-dy, l0y + frames[k, 3], hit, enter, leave)
        hit, enter, leave = _clip(dy, frames[k, 3] - l0y, hit, enter, leave)
        if hit and enter < leave:
            return True
    return False


def square_walls(half_size: float) -> np.ndarray:
    """(4, 4) segments (x0, y0, x1, y1) [m] of the square museum's faces, in the reference's
    order north, south, east, west (`museum_mj.sim.sensing.WALLS`)."""
    h = float(half_size)
    return np.array([[-h, h, h, h], [-h, -h, h, -h], [h, -h, h, h], [-h, -h, -h, h]])
