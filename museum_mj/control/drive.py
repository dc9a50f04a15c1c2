"""The drive law: an APF vector in the robot frame to left/right wheel speeds.

Heading error phi = atan2(Fy, Fx). The robot turns towards the vector at yaw rate
`turn_gain * phi` and moves forward at `v_max * min(|F| / force_saturation, 1) *
max(cos phi, 0)`, so it slows down when the heading error is large and does not drive
backwards. v_max = r * max_wheel_speed is each robot's own top speed, so a faster robot really
is faster under the same control. `force_saturation` (default 1.5, the largest learner weight
times the peak attraction; the old law used 1.0) is where the speed saturates: below it a
larger attraction weight drives faster (see `params.DriveParams`). Below `min_force` the robot
stands still. Wheel speeds beyond the maximum are saturated keeping their ratio (the turn
radius), as the backends also do.
"""

from __future__ import annotations

import numpy as np

from museum_mj.sim.diffdrive import body_to_wheels, saturate
from museum_mj.sim.scenario import DriveParams


def drive(
    force: np.ndarray,
    p: DriveParams,
    wheel_radius: np.ndarray,
    axle_length: np.ndarray,
    max_wheel_speed: np.ndarray,
) -> np.ndarray:
    """Wheel speeds (E, R, 2) rad/s for APF vectors `force` (E, R, 2) in the robot frame.

    wheel_radius, axle_length [m] and max_wheel_speed [rad/s] are (R,) per robot.
    """
    magnitude = np.hypot(force[..., 0], force[..., 1])
    phi = np.arctan2(force[..., 1], force[..., 0])
    moving = magnitude >= p.min_force
    v_max = wheel_radius * max_wheel_speed
    share = np.minimum(magnitude / p.force_saturation, 1.0)
    v = np.where(moving, v_max * share * np.maximum(np.cos(phi), 0.0), 0.0)
    yaw_rate = np.where(moving, p.turn_gain * phi, 0.0)
    wheels = body_to_wheels(v, yaw_rate, wheel_radius, axle_length)
    return saturate(wheels, max_wheel_speed)
