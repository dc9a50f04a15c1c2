"""Differential drive, once for everything: wheel speeds <-> body speeds, saturation, and
planar pose <-> free-joint coordinates.

Used by the controllers (the drive law), both backends (the twin's arc, MuJoCo's free joint),
the fidelity experiment and the renderer. Only numpy: importing this needs no physics engine.

Conventions: wheel speeds are (..., 2) left/right angular speeds in rad/s; forward speed v is
in m/s, yaw rate w in rad/s (counter-clockwise positive); a planar pose is (..., 3) x [m],
y [m], yaw [rad]; a free joint's coordinates are (..., 7) x, y, z [m] and the unit
quaternion (w, x, y, z).
"""

from __future__ import annotations

import numpy as np


def wheels_to_body(
    wheel_speeds: np.ndarray, wheel_radius: np.ndarray, axle_length: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(v [m/s], w [rad/s]) of (..., R, 2) wheel speeds: v = r (wr + wl) / 2, w = r (wr - wl) / L.

    wheel_radius and axle_length [m] broadcast against (..., R), e.g. (R,) per robot.
    """
    left, right = wheel_speeds[..., 0], wheel_speeds[..., 1]
    return wheel_radius * (right + left) / 2, wheel_radius * (right - left) / axle_length


def body_to_wheels(
    v: np.ndarray, yaw_rate: np.ndarray, wheel_radius: np.ndarray, axle_length: np.ndarray
) -> np.ndarray:
    """(..., R, 2) left/right wheel speeds [rad/s] for forward speed v [m/s] and yaw rate
    [rad/s], both (..., R): the inverse of `wheels_to_body`."""
    half = yaw_rate * axle_length / 2
    return np.stack([(v - half) / wheel_radius, (v + half) / wheel_radius], axis=-1)


def saturate(wheel_speeds: np.ndarray, max_wheel_speed: np.ndarray) -> np.ndarray:
    """Scale each robot's (left, right) pair so neither exceeds its maximum, keeping the ratio.

    Args:
        wheel_speeds: (..., R, 2) rad/s.
        max_wheel_speed: (R,) rad/s.
    Returns:
        (..., R, 2) rad/s, the turn radius of every pair unchanged.
    """
    peak = np.abs(wheel_speeds).max(axis=-1)
    scale = np.maximum(peak / max_wheel_speed, 1.0)
    return wheel_speeds / scale[..., None]


def pose_to_free_joint(poses: np.ndarray) -> np.ndarray:
    """(..., 7) free-joint coordinates of planar (..., 3) poses, the body origin on the floor."""
    half = poses[..., 2] / 2
    zero = np.zeros_like(half)
    return np.stack(
        [poses[..., 0], poses[..., 1], zero, np.cos(half), zero, zero, np.sin(half)], axis=-1
    )


def free_joint_to_pose(coords: np.ndarray) -> np.ndarray:
    """(..., 3) planar pose of (..., 7) free-joint coordinates: the yaw of the quaternion."""
    w, qx, qy, qz = coords[..., 3], coords[..., 4], coords[..., 5], coords[..., 6]
    yaw = np.arctan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return np.stack([coords[..., 0], coords[..., 1], yaw], axis=-1)


def free_joint_tilt(coords: np.ndarray) -> np.ndarray:
    """(...) angle between the body's up axis and the world's, rad, of (..., 7) coordinates."""
    qx, qy = coords[..., 4], coords[..., 5]
    return np.arccos(np.clip(1 - 2 * (qx * qx + qy * qy), -1.0, 1.0))
