"""NumPy in, NumPy out: the engine's per-robot functions on whole batches, for the tests.

Each call copies its inputs into Warp arrays on the CPU, launches one kernel over (episode,
robot) and copies the results back; the signatures follow the reference functions
(`museum_mj.sim.sensing.sense`, `museum_mj.control.apf.apf_forces`,
`museum_mj.control.drive.drive`) and return the same types, so results compare directly.
The engine's step will keep its state in Warp arrays instead and copy nothing.
"""

from __future__ import annotations

import numpy as np

from museum_mj.control.apf import APFForces
from museum_mj.engine import kernels
from museum_mj.engine._warp import wp
from museum_mj.engine.apf import apf_knots
from museum_mj.engine.drive import drive_law
from museum_mj.sim.params import APFParams, DriveParams
from museum_mj.sim.sensing import Readings

DEVICE = "cpu"


def _in(a: np.ndarray, dtype: type = wp.float64) -> wp.array:
    return wp.array(np.ascontiguousarray(a), dtype=dtype, device=DEVICE)


def _out(shape: tuple[int, ...], dtype: type = wp.float64) -> wp.array:
    return wp.zeros(shape, dtype=dtype, device=DEVICE)


def sense(
    poses: np.ndarray,
    targets: np.ndarray,
    walls: np.ndarray,
    sensing_range: float,
    obstacles: np.ndarray | None = None,
) -> tuple[Readings, np.ndarray]:
    """Readings of robots at `poses` (E, R, 3; m, m, rad) among `targets` (E, M, 2; m) and
    wall segments `walls` (W, 4; x0, y0, x1, y1 in m) within `sensing_range` m, hidden by
    `obstacles` (P, 7, `sim.arena.obstacle_frames`; default none), and the (E, R) number of
    targets each robot senses. `Readings.wall_xy` is (E, R, W, 2) here."""
    n_episodes, n_robots = poses.shape[:2]
    n_targets, n_walls = targets.shape[1], walls.shape[0]
    out = {
        "target_xy": _out((n_episodes, n_robots, n_targets, 2)),
        "target_seen": _out((n_episodes, n_robots, n_targets), wp.bool),
        "robot_xy": _out((n_episodes, n_robots, n_robots, 2)),
        "robot_seen": _out((n_episodes, n_robots, n_robots), wp.bool),
        "wall_xy": _out((n_episodes, n_robots, n_walls, 2)),
        "wall_seen": _out((n_episodes, n_robots, n_walls), wp.bool),
    }
    n_seen = _out((n_episodes, n_robots), wp.int32)
    frames = np.zeros((0, 7)) if obstacles is None else obstacles
    inputs = [_in(poses), _in(targets), _in(walls), _in(frames), float(sensing_range),
              *out.values(), n_seen]  # fmt: skip
    wp.launch(kernels.sense_kernel, dim=(n_episodes, n_robots), inputs=inputs, device=DEVICE)
    return Readings(**{k: v.numpy() for k, v in out.items()}), n_seen.numpy()


def _readings_in(readings: Readings) -> list[wp.array]:
    return [
        _in(readings.target_xy),
        _in(readings.target_seen, wp.bool),
        _in(readings.robot_xy),
        _in(readings.robot_seen, wp.bool),
        _in(readings.wall_xy),
        _in(readings.wall_seen, wp.bool),
    ]


def apf_forces(
    readings: Readings, attraction_weight: np.ndarray, p: APFParams, sensing_range: float
) -> APFForces:
    """The APF vector's parts (E, R, 2 each, robot frame, dimensionless) from `readings`.

    attraction_weight: (E, R) one weight per robot or (E, R, M) one per target, as in the
    reference; `sensing_range` in m.
    """
    n_episodes, n_robots, n_targets = readings.target_seen.shape
    weight = np.asarray(attraction_weight, dtype=float)
    if weight.shape == (n_episodes, n_robots):
        weight = np.repeat(weight[..., None], n_targets, axis=-1)
    elif weight.shape != (n_episodes, n_robots, n_targets):
        raise ValueError(
            f"attraction_weight: expected shape {(n_episodes, n_robots)} or "
            f"{(n_episodes, n_robots, n_targets)}, got {weight.shape}"
        )
    parts = _out((n_episodes, n_robots, 3, 2))
    inputs = [*_readings_in(readings), _in(weight), apf_knots(p, sensing_range), parts]
    wp.launch(kernels.apf_kernel, dim=(n_episodes, n_robots), inputs=inputs, device=DEVICE)
    a = parts.numpy()
    return APFForces(a[:, :, 0], a[:, :, 1], a[:, :, 2])


def drive(
    force: np.ndarray,
    p: DriveParams,
    wheel_radius: np.ndarray,
    axle_length: np.ndarray,
    max_wheel_speed: np.ndarray,
) -> np.ndarray:
    """Wheel speeds (E, R, 2) rad/s for APF vectors `force` (E, R, 2) in the robot frame;
    wheel_radius, axle_length [m] and max_wheel_speed [rad/s] are (R,) per robot."""
    n_episodes, n_robots = force.shape[:2]
    wheels = _out((n_episodes, n_robots, 2))
    per_robot = [_in(np.broadcast_to(v, (n_robots,))) for v in (wheel_radius, axle_length,
                                                               max_wheel_speed)]  # fmt: skip
    inputs = [_in(force), drive_law(p), *per_robot, wheels]
    wp.launch(kernels.drive_kernel, dim=(n_episodes, n_robots), inputs=inputs, device=DEVICE)
    return wheels.numpy()


def nearest_points(points: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """(N, W, 2) nearest point [m] of each segment (W, 4) to each of the points (N, 2) [m]."""
    nearest = _out((points.shape[0], walls.shape[0], 2))
    dim = (points.shape[0], walls.shape[0])
    wp.launch(kernels.nearest_kernel, dim=dim, inputs=[_in(points), _in(walls), nearest],
              device=DEVICE)  # fmt: skip
    return nearest.numpy()


def hypot(xy: np.ndarray) -> np.ndarray:
    """(N,) the engine's `hypot` of (N, 2) legs."""
    out = _out((xy.shape[0],))
    wp.launch(kernels.hypot_kernel, dim=xy.shape[0], inputs=[_in(xy), out], device=DEVICE)
    return out.numpy()
