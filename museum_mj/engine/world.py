"""The world around the robots for one episode, as Warp functions: targets and wander.

Everything of a step that is not a weight policy lives here and in `engine.twin` (the
kinematic twin's step) and `engine.metrics` (the metric sums). Each function takes the
episode's index e and works on all of its robots or targets, in the arithmetic order of the
NumPy reference, so that it agrees with it bit for bit:

- `targets_reset`, `targets_step`: `museum_mj.sim.targets.RandomHeadingWalk`, its Gaussian
  heading steps pre-drawn (E, steps, M) as `BlockNoise` draws them;
- `wander_vector`, `wander_turned`: `museum_mj.control.wander.Wander` with the strength
  scaling of `museum_mj.control.Controller.act`, its uniforms pre-drawn (E, steps, R, 2);
- `wheels_to_body`: `museum_mj.sim.diffdrive.wheels_to_body` for one robot.

Angles are wrapped as the reference's `(a + pi) % (2 pi) - pi`, NumPy's `remainder` rebuilt
from `fmod` (`wp.mod`). Constants are formed in Python: literal arithmetic inside a Warp
function runs in float32.
"""

from __future__ import annotations

import numpy as np

from museum_mj.engine._warp import wp
from museum_mj.sim.scenario import Scenario

_PI = float(np.pi)
_TWO_PI = 2 * np.pi
_STRAIGHT = 1e-9  # rad: below this turn per step the twin's arc is a straight line
_MIN_DIST = 1e-12  # m: the separation's guard against robots on top of each other


@wp.struct
class TargetWalk:
    """`RandomHeadingWalk`'s constants: speed [m/s], control step dt [s], heading step
    deviation sigma [rad], the bounds |x| <= bound_x, |y| <= bound_y [m] of a target's
    centre, its radius [m] and the museum's obstacles (P, 7), which turn it back."""

    speed: wp.float64
    dt: wp.float64
    sigma: wp.float64
    bound_x: wp.float64
    bound_y: wp.float64
    radius: wp.float64
    obstacles: wp.array2d(dtype=wp.float64)


def target_walk(sc: Scenario) -> TargetWalk:
    """The Warp struct of a scenario's target walk, its constants formed as the reference's."""
    from museum_mj.engine.arrays import DEVICE
    from museum_mj.sim.arena import obstacle_frames

    walk = TargetWalk()
    walk.speed = float(sc.targets.speed)
    walk.dt = float(sc.control_dt)
    walk.sigma = float(sc.targets.heading_noise * np.sqrt(sc.control_dt))
    hx, hy = sc.museum.half
    walk.bound_x = float(hx - sc.targets.radius)
    walk.bound_y = float(hy - sc.targets.radius)
    walk.radius = float(sc.targets.radius)
    walk.obstacles = wp.array(obstacle_frames(sc.museum), dtype=wp.float64, device=DEVICE)
    return walk


@wp.func
def wrap_angle(a: wp.float64) -> wp.float64:
    """(a + pi) % (2 pi) - pi [rad] with NumPy's floored `%` (the sign of the divisor)."""
    two_pi = wp.float64(_TWO_PI)
    m = a + wp.float64(_PI)
    if not (wp.abs(m) < two_pi):  # fmod is exact and returns m itself when |m| < 2 pi
        m = wp.mod(m, two_pi)
    if m != wp.float64(0.0):
        if m < wp.float64(0.0):
            m = m + two_pi
    else:
        m = wp.float64(0.0)  # NumPy gives +0 for a positive divisor
    return m - wp.float64(_PI)


@wp.func
def targets_reset(
    e: wp.int32,
    start: wp.array3d(dtype=wp.float64),
    walk: TargetWalk,
    position: wp.array3d(dtype=wp.float64),
    heading: wp.array2d(dtype=wp.float64),
):
    """Start positions (E, M, 2) [m] and headings (E, M) [rad] of episode e's targets from its
    uniforms `start` (E, M, 3) (`museum_mj.sim.targets.start_uniforms`)."""
    two = wp.float64(2.0)
    one = wp.float64(1.0)
    for m in range(start.shape[1]):
        position[e, m, 0] = (start[e, m, 0] * two - one) * walk.bound_x
        position[e, m, 1] = (start[e, m, 1] * two - one) * walk.bound_y
        heading[e, m] = start[e, m, 2] * two * wp.float64(_PI) - wp.float64(_PI)


@wp.func
def _mirror(p: wp.float64, bound: wp.float64) -> tuple[wp.bool, wp.float64]:
    """(crossed, p mirrored back inside [-bound, bound]) of one coordinate [m]."""
    if wp.abs(p) > bound:
        sign = wp.float64(1.0)
        if p < wp.float64(0.0):
            sign = wp.float64(-1.0)
        return True, sign * wp.float64(2.0) * bound - p
    return False, p


@wp.func
def _deflect(
    old_x: wp.float64,
    old_y: wp.float64,
    px: wp.float64,
    py: wp.float64,
    h: wp.float64,
    walk: TargetWalk,
) -> tuple[wp.float64, wp.float64, wp.float64]:
    """A target moving from (old_x, old_y) to (px, py) [m] at heading h [rad] among the
    obstacles, as `museum_mj.sim.arena.reflect_targets`: a disc that would enter one stays
    and turns as reflected off the face it met (heading not wrapped)."""
    for k in range(walk.obstacles.shape[0]):
        c = walk.obstacles[k, 5]
        s = walk.obstacles[k, 6]
        nx = px - walk.obstacles[k, 0]
        ny = py - walk.obstacles[k, 1]
        lx = c * nx + s * ny
        ly = c * ny - s * nx
        reach_x = walk.obstacles[k, 2] + walk.radius
        if wp.abs(lx) < reach_x and wp.abs(ly) < walk.obstacles[k, 3] + walk.radius:
            yaw = walk.obstacles[k, 4]
            ox = old_x - walk.obstacles[k, 0]
            oy = old_y - walk.obstacles[k, 1]
            if wp.abs(c * ox + s * oy) >= reach_x:  # it came through a face across x
                h = (wp.float64(_PI) - (h - yaw)) + yaw
            else:
                h = (-(h - yaw)) + yaw
            px = old_x
            py = old_y
    return px, py, h


@wp.func
def targets_step(
    e: wp.int32,
    k: wp.int32,
    noise: wp.array3d(dtype=wp.float64),
    walk: TargetWalk,
    position: wp.array3d(dtype=wp.float64),
    heading: wp.array2d(dtype=wp.float64),
):
    """Advance episode e's targets one control step in place, with the standard normals
    noise[e, k] (noise: (E, steps, M)); position (E, M, 2) m, heading (E, M) rad."""
    for m in range(position.shape[1]):
        h = heading[e, m] + walk.sigma * noise[e, k, m]
        px = position[e, m, 0] + walk.speed * wp.cos(h) * walk.dt
        py = position[e, m, 1] + walk.speed * wp.sin(h) * walk.dt
        over_x, px = _mirror(px, walk.bound_x)
        over_y, py = _mirror(py, walk.bound_y)
        if over_x:
            h = wp.float64(_PI) - h
        if over_y:
            h = -h
        px, py, h = _deflect(position[e, m, 0], position[e, m, 1], px, py, h, walk)
        position[e, m, 0] = px
        position[e, m, 1] = py
        heading[e, m] = wrap_angle(h)


@wp.func
def wander_vector(
    e: wp.int32,
    k: wp.int32,
    uniforms: wp.array4d(dtype=wp.float64),
    target_seen: wp.array3d(dtype=wp.bool),
    turn_probability: wp.float64,
    strength: wp.float64,
    heading: wp.array2d(dtype=wp.float64),
    vector: wp.array3d(dtype=wp.float64),
):
    """Episode e's wander vectors (E, R, 2) in the robot frame, scaled by `strength` and zero
    for a robot that senses a target; updates the desired headings (E, R) rad in place.

    uniforms: (E, steps, R, 2) in [0, 1), step k's pair per robot: the turn decision
    (u < turn_probability) and the new heading (2 pi u - pi). target_seen: (E, R, M).
    """
    for r in range(heading.shape[1]):
        h = heading[e, r]
        if uniforms[e, k, r, 0] < turn_probability:
            h = uniforms[e, k, r, 1] * wp.float64(2.0) * wp.float64(_PI) - wp.float64(_PI)
        searching = wp.bool(True)
        for m in range(target_seen.shape[2]):
            if target_seen[e, r, m]:
                searching = False
        vx = wp.float64(0.0)
        vy = wp.float64(0.0)
        if searching:
            vx = wp.cos(h) * strength  # a factor 1.0 leaves the unit vector as it is
            vy = wp.sin(h) * strength
        else:
            h = wp.float64(0.0)
        heading[e, r] = h
        vector[e, r, 0] = vx
        vector[e, r, 1] = vy


@wp.func
def wheels_to_body(
    left: wp.float64, right: wp.float64, wheel_radius: wp.float64, axle_length: wp.float64
) -> tuple[wp.float64, wp.float64]:
    """(v [m/s], yaw rate [rad/s]) of wheel speeds [rad/s], as `sim.diffdrive.wheels_to_body`."""
    v = wheel_radius * (right + left) / wp.float64(2.0)
    return v, wheel_radius * (right - left) / axle_length


@wp.func
def wander_turned(
    e: wp.int32,
    wheels: wp.array3d(dtype=wp.float64),
    wheel_radius: wp.array(dtype=wp.float64),
    axle_length: wp.array(dtype=wp.float64),
    dt: wp.float64,
    heading: wp.array2d(dtype=wp.float64),
):
    """Dead-reckon the rotation commanded by wheels (E, R, 2) rad/s over dt s into episode e's
    desired headings (E, R) rad; wheel_radius, axle_length (R,) m."""
    for r in range(heading.shape[1]):
        _, yaw_rate = wheels_to_body(wheels[e, r, 0], wheels[e, r, 1], wheel_radius[r],
                                     axle_length[r])  # fmt: skip
        heading[e, r] = wrap_angle(heading[e, r] - yaw_rate * dt)
