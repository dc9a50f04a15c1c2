"""The drive law of one robot, as `museum_mj.control.drive.drive` with
`museum_mj.sim.diffdrive.body_to_wheels` and `saturate`, operation for operation; a division
whose result is known exactly without it (a share or a scale of 1) is left out, and so is
the cosine of a heading error past a quarter turn, whose positive part is exactly 0."""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.geometry import hypot
from museum_mj.sim.params import DriveParams

# A heading error (rad) past which cos is negative by far more than its rounding (cos(1.5708)
# is -3.7e-6), so max(cos, 0) is 0 without it; formed in Python, as Warp makes literals
# float32
_PAST_QUARTER_TURN = 1.5708


@wp.struct
class DriveLaw:
    """`params.DriveParams`: turn gain [1/s], standstill and saturation forces
    (dimensionless)."""

    turn_gain: wp.float64
    min_force: wp.float64
    force_saturation: wp.float64


def drive_law(p: DriveParams) -> DriveLaw:
    """The Warp struct of a scenario's `DriveParams`."""
    law = DriveLaw()
    law.turn_gain = float(p.turn_gain)
    law.min_force = float(p.min_force)
    law.force_saturation = float(p.force_saturation)
    return law


@wp.func
def drive_robot(
    fx: wp.float64,
    fy: wp.float64,
    law: DriveLaw,
    wheel_radius: wp.float64,
    axle_length: wp.float64,
    max_wheel_speed: wp.float64,
) -> tuple[wp.float64, wp.float64]:
    """(left, right) wheel speeds [rad/s] for the APF vector (fx, fy) in the robot frame, of a
    robot with wheel_radius and axle_length [m] and max_wheel_speed [rad/s], saturated
    keeping their ratio."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    magnitude = hypot(fx, fy)
    phi = wp.atan2(fy, fx)
    v = zero
    yaw_rate = zero
    if magnitude >= law.min_force:
        v_max = wheel_radius * max_wheel_speed
        share = one
        if not (magnitude >= law.force_saturation):  # else magnitude / saturation >= 1
            share = wp.min(magnitude / law.force_saturation, one)
        ahead = zero
        if wp.abs(phi) < wp.float64(_PAST_QUARTER_TURN):
            ahead = wp.max(wp.cos(phi), zero)
        v = v_max * share * ahead
        yaw_rate = law.turn_gain * phi
    half = yaw_rate * axle_length / wp.float64(2.0)
    left = (v - half) / wheel_radius
    right = (v + half) / wheel_radius
    return saturated(left, right, max_wheel_speed)


@wp.func
def saturated(
    left: wp.float64, right: wp.float64, max_wheel_speed: wp.float64
) -> tuple[wp.float64, wp.float64]:
    """(left, right) [rad/s] scaled by max(max(|left|, |right|) / max_wheel_speed, 1), as
    `sim.diffdrive.saturate`. Within the maximum the scale is exactly 1 (x / m <= 1 for
    x <= m) and x / 1 is x, so the divisions are left out there."""
    peak = wp.max(wp.abs(left), wp.abs(right))
    if peak <= max_wheel_speed:
        return left, right
    scale = wp.max(peak / max_wheel_speed, wp.float64(1.0))
    return left / scale, right / scale
