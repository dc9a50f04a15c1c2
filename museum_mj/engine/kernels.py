"""Thin kernels that launch the engine's per-robot functions once per (episode, robot).

They exist to test the functions against the NumPy reference (`museum_mj.engine.arrays`
wraps them); the engine's step will call the same functions from one thread per episode.
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.apf import APFKnots, apf_robot
from museum_mj.engine.drive import DriveLaw, drive_robot
from museum_mj.engine.geometry import hypot, nearest_on_segment
from museum_mj.engine.sensing import sense_robot

# No fused multiply-add: NumPy rounds every product and sum, and so must the engine to agree
# in the last bit (CUDA fuses by default; every module holding engine kernels sets this)
wp.set_module_options({"fuse_fp": False, "enable_backward": False})  # no adjoints


@wp.kernel
def sense_kernel(
    poses: wp.array3d(dtype=wp.float64),
    targets: wp.array3d(dtype=wp.float64),
    walls: wp.array2d(dtype=wp.float64),
    obstacles: wp.array2d(dtype=wp.float64),
    sensing_range: wp.float64,
    target_xy: wp.array4d(dtype=wp.float64),
    target_seen: wp.array3d(dtype=wp.bool),
    robot_xy: wp.array4d(dtype=wp.float64),
    robot_seen: wp.array3d(dtype=wp.bool),
    wall_xy: wp.array4d(dtype=wp.float64),
    wall_seen: wp.array3d(dtype=wp.bool),
    n_targets_seen: wp.array2d(dtype=wp.int32),
):
    e, r = wp.tid()
    n_targets_seen[e, r] = sense_robot(
        e, r, poses, targets, walls, obstacles, sensing_range,
        target_xy, target_seen, robot_xy, robot_seen, wall_xy, wall_seen,
    )  # fmt: skip


@wp.kernel
def apf_kernel(
    target_xy: wp.array4d(dtype=wp.float64),
    target_seen: wp.array3d(dtype=wp.bool),
    robot_xy: wp.array4d(dtype=wp.float64),
    robot_seen: wp.array3d(dtype=wp.bool),
    wall_xy: wp.array4d(dtype=wp.float64),
    wall_seen: wp.array3d(dtype=wp.bool),
    weights: wp.array3d(dtype=wp.float64),
    knots: APFKnots,
    parts: wp.array4d(dtype=wp.float64),
):
    """parts: (E, R, 3, 2) attraction, robot repulsion, wall repulsion."""
    e, r = wp.tid()
    attraction, robots, walls = apf_robot(
        e, r, target_xy, target_seen, robot_xy, robot_seen, wall_xy, wall_seen, weights, knots
    )
    for i in range(2):
        parts[e, r, 0, i] = attraction[i]
        parts[e, r, 1, i] = robots[i]
        parts[e, r, 2, i] = walls[i]


@wp.kernel
def drive_kernel(
    force: wp.array3d(dtype=wp.float64),
    law: DriveLaw,
    wheel_radius: wp.array(dtype=wp.float64),
    axle_length: wp.array(dtype=wp.float64),
    max_wheel_speed: wp.array(dtype=wp.float64),
    wheels: wp.array3d(dtype=wp.float64),
):
    e, r = wp.tid()
    left, right = drive_robot(
        force[e, r, 0], force[e, r, 1], law, wheel_radius[r], axle_length[r], max_wheel_speed[r]
    )
    wheels[e, r, 0] = left
    wheels[e, r, 1] = right


@wp.kernel
def nearest_kernel(
    points: wp.array2d(dtype=wp.float64),
    walls: wp.array2d(dtype=wp.float64),
    nearest: wp.array3d(dtype=wp.float64),
):
    i, w = wp.tid()
    qx, qy = nearest_on_segment(
        points[i, 0], points[i, 1], walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3]
    )
    nearest[i, w, 0] = qx
    nearest[i, w, 1] = qy


@wp.kernel
def hypot_kernel(xy: wp.array2d(dtype=wp.float64), out: wp.array(dtype=wp.float64)):
    i = wp.tid()
    out[i] = hypot(xy[i, 0], xy[i, 1])
