"""Sensing for one robot of one episode, as `museum_mj.sim.sensing.sense` computes it.

Each object's offset is formed in the world frame (target - robot, other - robot, nearest
wall point - robot), its range from that offset with glibc's `hypot` (so |a - b| == |b - a|
and seeing is mutual, the boundary included; `hypot` is computed only near the boundary, see
`engine.geometry.within`), then one rotation gives the robot frame (x forward, y left).
Unseen objects read as zero; a robot never senses itself. An obstacle between a robot and a
target or another robot hides it (`engine.geometry.blocked`, from the lower-numbered robot of
a pair, so seeing stays mutual), as `museum_mj.sim.sensing.occluded`.
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.geometry import blocked, nearest_on_segment, rotate_into, within


@wp.func
def read_offset(
    dx: wp.float64, dy: wp.float64, yaw: wp.float64, c: wp.float64, s: wp.float64,
    turned: wp.bool, sensing_range: wp.float64,
) -> tuple[wp.bool, wp.float64, wp.float64, wp.float64, wp.float64, wp.bool]:  # fmt: skip
    """(seen, forward [m], left [m], c, s, turned) of a world offset (dx, dy) [m] from a robot
    of yaw `yaw` rad: seen within `sensing_range` m, boundary included; zero if unseen. c and
    s are the yaw's cosine and sine once `turned`, computed here at the robot's first object
    seen (a robot that senses nothing needs neither). `hypot` decides only near the boundary
    (`engine.geometry.within`)."""
    if within(dx, dy, sensing_range):
        if not turned:
            c = wp.cos(yaw)
            s = wp.sin(yaw)
        lx, ly = rotate_into(dx, dy, c, s)
        return True, lx, ly, c, s, True
    return False, wp.float64(0.0), wp.float64(0.0), c, s, turned


@wp.func
def sense_robot(
    e: wp.int32,
    r: wp.int32,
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
) -> wp.int32:
    """Write robot r's readings of episode e; returns how many targets it senses.

    Args:
        poses: (E, R, 3) x [m], y [m], yaw [rad]. targets: (E, M, 2) m.
        walls: (W, 4) segments x0, y0, x1, y1 [m], shared by the batch's episodes.
        obstacles: (P, 7) `museum_mj.sim.arena.obstacle_frames`, P = 0 for an open room.
        sensing_range: m.
        target_xy, robot_xy, wall_xy: (E, R, M | R | W, 2) outputs, m, in the robot frame.
        target_seen, robot_seen, wall_seen: (E, R, M | R | W) outputs.
    """
    x = poses[e, r, 0]
    y = poses[e, r, 1]
    yaw = poses[e, r, 2]
    c = wp.float64(0.0)  # cos and sin of the yaw, from the first object seen (`read_offset`)
    s = wp.float64(0.0)
    turned = wp.bool(False)
    n_seen = wp.int32(0)
    for m in range(targets.shape[1]):
        seen, lx, ly, c, s, turned = read_offset(targets[e, m, 0] - x, targets[e, m, 1] - y, yaw,
                                                 c, s, turned, sensing_range)  # fmt: skip
        if seen and blocked(x, y, targets[e, m, 0], targets[e, m, 1], obstacles):
            seen = False
            lx = wp.float64(0.0)
            ly = wp.float64(0.0)
        target_seen[e, r, m] = seen
        target_xy[e, r, m, 0] = lx
        target_xy[e, r, m, 1] = ly
        if seen:
            n_seen += 1
    for j in range(poses.shape[1]):
        seen = wp.bool(False)
        lx = wp.float64(0.0)
        ly = wp.float64(0.0)
        if j != r:
            seen, lx, ly, c, s, turned = read_offset(poses[e, j, 0] - x, poses[e, j, 1] - y,
                                                     yaw, c, s, turned, sensing_range)  # fmt: skip
            if seen and obstacles.shape[0] > 0:
                lo = wp.min(r, j)
                hi = wp.max(r, j)
                if blocked(poses[e, lo, 0], poses[e, lo, 1], poses[e, hi, 0], poses[e, hi, 1],
                           obstacles):  # fmt: skip
                    seen = False
                    lx = wp.float64(0.0)
                    ly = wp.float64(0.0)
        robot_seen[e, r, j] = seen
        robot_xy[e, r, j, 0] = lx
        robot_xy[e, r, j, 1] = ly
    for w in range(walls.shape[0]):
        qx, qy = nearest_on_segment(x, y, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3])
        seen, lx, ly, c, s, turned = read_offset(qx - x, qy - y, yaw, c, s, turned,
                                                 sensing_range)  # fmt: skip
        wall_seen[e, r, w] = seen
        wall_xy[e, r, w, 0] = lx
        wall_xy[e, r, w, 1] = ly
    return n_seen
