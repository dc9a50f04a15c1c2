"""The kinematic twin's step for one episode, as `museum_mj.sim.backends.kinematic.twin_step`.

Every robot drives the exact circular arc of its wheel speeds over the control step, then
each pair closer than the sum of their chassis radii is pushed apart along the line of
centres, each by half the overlap (all pushes from the positions after the arc), then every
centre is clamped at least one chassis radius inside the walls. A pair whose squared distance
is clearly above the square of the sum of their radii (`engine.geometry.beyond`'s band) does
not overlap, and its push, a zero of either sign added to a sum that starts at +0 and so
never is -0, is left out with its square root and divisions. Before all that the wheel
speeds are saturated as `BatchBackend.set_wheel_speeds` saturates what it is sent.

The clamp reads the wall segments (W, 4) but keeps every robot inside their bounding box,
the outer walls (for the square museum the reference's box exactly: -h + c == -(h - c) in
floating point). Obstacles are oriented rectangles (`museum_mj.sim.arena.obstacle_frames`):
each robot is then pushed out of each in turn (`push_out_robot`, as
`museum_mj.sim.arena.push_out`).
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.drive import saturated
from museum_mj.engine.geometry import _ABOVE, hypot
from museum_mj.engine.world import _MIN_DIST, _STRAIGHT, wheels_to_body, wrap_angle


@wp.func
def arc(
    x: wp.float64,
    y: wp.float64,
    yaw: wp.float64,
    v: wp.float64,
    yaw_rate: wp.float64,
    dt: wp.float64,
) -> tuple[wp.float64, wp.float64, wp.float64]:
    """The pose (x [m], y [m], yaw [rad]) after dt s at forward speed v [m/s] and yaw_rate
    [rad/s]: the chord v dt sinc(dyaw / 2) along the mean heading, a straight line when
    |dyaw| < 1e-9 rad."""
    dyaw = yaw_rate * dt
    half = wp.float64(1.0)
    ratio = wp.float64(1.0)
    if not (wp.abs(dyaw) < wp.float64(_STRAIGHT)):
        half = dyaw / wp.float64(2.0)
        ratio = wp.sin(half) / half
    chord = v * dt * ratio
    mid = yaw + dyaw / wp.float64(2.0)
    return x + chord * wp.cos(mid), y + chord * wp.sin(mid), wrap_angle(yaw + dyaw)


@wp.func
def saturate(
    e: wp.int32, wheels: wp.array3d(dtype=wp.float64), max_wheel_speed: wp.array(dtype=wp.float64)
):
    """Scale episode e's (left, right) wheel speeds (E, R, 2) rad/s in place so neither
    exceeds the robot's max_wheel_speed (R,) rad/s, as `sim.diffdrive.saturate`."""
    for r in range(wheels.shape[1]):
        left, right = saturated(wheels[e, r, 0], wheels[e, r, 1], max_wheel_speed[r])
        wheels[e, r, 0] = left
        wheels[e, r, 1] = right


@wp.func
def bounds(walls: wp.array2d(dtype=wp.float64)) -> wp.vec4d:
    """(x_min, y_min, x_max, y_max) [m] of the wall segments (W, 4), W >= 1."""
    lo_x = wp.min(walls[0, 0], walls[0, 2])
    lo_y = wp.min(walls[0, 1], walls[0, 3])
    hi_x = wp.max(walls[0, 0], walls[0, 2])
    hi_y = wp.max(walls[0, 1], walls[0, 3])
    for w in range(1, walls.shape[0]):
        lo_x = wp.min(lo_x, wp.min(walls[w, 0], walls[w, 2]))
        lo_y = wp.min(lo_y, wp.min(walls[w, 1], walls[w, 3]))
        hi_x = wp.max(hi_x, wp.max(walls[w, 0], walls[w, 2]))
        hi_y = wp.max(hi_y, wp.max(walls[w, 1], walls[w, 3]))
    return wp.vec4d(lo_x, lo_y, hi_x, hi_y)


@wp.func
def push_out_robot(
    e: wp.int32,
    r: wp.int32,
    radius: wp.float64,
    frames: wp.array2d(dtype=wp.float64),
    poses: wp.array3d(dtype=wp.float64),
):
    """Move robot r's disc of `radius` m out of each obstacle (P, 7) in turn, in place: a
    centre inside goes to the nearest face (the length's on a tie), an overlap is pushed
    along the line from the nearest point until the disc touches."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    for k in range(frames.shape[0]):
        cx = frames[k, 0]
        cy = frames[k, 1]
        hx = frames[k, 2]
        hy = frames[k, 3]
        c = frames[k, 5]
        s = frames[k, 6]
        dx = poses[e, r, 0] - cx
        dy = poses[e, r, 1] - cy
        lx = c * dx + s * dy
        ly = c * dy - s * dx
        if wp.abs(lx) < hx + radius and wp.abs(ly) < hy + radius:
            qx = wp.clamp(lx, -hx, hx)
            qy = wp.clamp(ly, -hy, hy)
            vx = lx - qx
            vy = ly - qy
            dist = hypot(vx, vy)
            inside = vx == zero and vy == zero
            if inside or dist < radius:
                ox = lx
                oy = ly
                if inside:
                    if hx - wp.abs(lx) <= hy - wp.abs(ly):
                        ox = one * (hx + radius)
                        if lx < zero:
                            ox = -one * (hx + radius)
                    else:
                        oy = one * (hy + radius)
                        if ly < zero:
                            oy = -one * (hy + radius)
                else:
                    scale = radius / wp.max(dist, wp.float64(_MIN_DIST))
                    ox = qx + vx * scale
                    oy = qy + vy * scale
                poses[e, r, 0] = cx + (c * ox - s * oy)
                poses[e, r, 1] = cy + (s * ox + c * oy)


@wp.func
def twin_step(
    e: wp.int32,
    wheels: wp.array3d(dtype=wp.float64),
    wheel_radius: wp.array(dtype=wp.float64),
    axle_length: wp.array(dtype=wp.float64),
    chassis_radius: wp.array(dtype=wp.float64),
    walls: wp.array2d(dtype=wp.float64),
    obstacles: wp.array2d(dtype=wp.float64),
    dt: wp.float64,
    poses: wp.array3d(dtype=wp.float64),
    push: wp.array3d(dtype=wp.float64),
):
    """Move episode e's robots one control step in place.

    Args:
        wheels: (E, R, 2) saturated left/right wheel speeds, rad/s.
        wheel_radius, axle_length, chassis_radius: (R,) m.
        walls: (W, 4) segments x0, y0, x1, y1 [m]. obstacles: (P, 7) obstacle frames.
        dt: control step, s.
        poses: (E, R, 3) x [m], y [m], yaw [rad], updated in place.
        push: (E, R, 2) scratch for the separation's displacements, m.
    """
    n = poses.shape[1]
    for r in range(n):
        v, w = wheels_to_body(wheels[e, r, 0], wheels[e, r, 1], wheel_radius[r], axle_length[r])
        x, y, yaw = arc(poses[e, r, 0], poses[e, r, 1], poses[e, r, 2], v, w, dt)
        poses[e, r, 0] = x
        poses[e, r, 1] = y
        poses[e, r, 2] = yaw
    zero = wp.float64(0.0)
    half = wp.float64(0.5)
    for i in range(n):
        sx = zero
        sy = zero
        for j in range(n):
            if j == i:  # the reference's diagonal adds an exact zero
                continue
            dx = poses[e, i, 0] - poses[e, j, 0]
            dy = poses[e, i, 1] - poses[e, j, 1]
            square = dx * dx + dy * dy
            contact = chassis_radius[i] + chassis_radius[j]
            if square <= contact * contact * wp.float64(_ABOVE):  # else no overlap (docstring)
                dist = wp.sqrt(square)  # np.linalg.norm's order
                overlap = wp.max(contact - dist, zero)
                guard = wp.max(dist, wp.float64(_MIN_DIST))
                sx = sx + half * overlap * (dx / guard)
                sy = sy + half * overlap * (dy / guard)
        push[e, i, 0] = sx
        push[e, i, 1] = sy
    box = bounds(walls)
    for r in range(n):
        c = chassis_radius[r]
        for k in range(2):
            inner = wp.max(poses[e, r, k] + push[e, r, k], box[k] + c)
            poses[e, r, k] = wp.min(inner, box[k + 2] - c)
        push_out_robot(e, r, c, obstacles, poses)
