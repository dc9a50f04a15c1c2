"""The ideal kinematic twin: a unicycle per robot driven by the same wheel speeds, in numpy.

Forward speed v = r (wr + wl) / 2 and yaw rate w = r (wr - wl) / L are integrated exactly over
each control step (a circular arc). Contacts are replaced by one documented rule applied after
the arc: each pair of robots closer than the sum of their chassis radii is pushed apart along
the line of centres, each by half the overlap; then every robot is clamped inside the walls
(its centre at least one chassis radius from every wall face).
"""

from __future__ import annotations

import numpy as np

from museum_mj.sim.arena import contain
from museum_mj.sim.backend_table import Capabilities
from museum_mj.sim.backends.base import BatchBackend
from museum_mj.sim.diffdrive import wheels_to_body
from museum_mj.sim.scenario import Scenario


def twin_step(poses: np.ndarray, wheel_speeds: np.ndarray, sc: Scenario) -> np.ndarray:
    """Where the twin puts robots at `poses` (E, R, 3) after one control step of the
    (already saturated) `wheel_speeds` (E, R, 2) rad/s: the arc, then the contact rule."""
    r, axle = sc.robot_values("wheel_radius"), sc.robot_values("axle_length")
    dt = sc.control_dt
    v, w = wheels_to_body(wheel_speeds, r, axle)
    x, y, yaw = poses[..., 0], poses[..., 1], poses[..., 2]
    dyaw = w * dt
    straight = np.abs(dyaw) < 1e-9
    # chord of the arc: v dt sinc(dyaw/2) along the mean heading; exact for any dyaw
    half = np.where(straight, 1.0, dyaw / 2)
    chord = v * dt * np.where(straight, 1.0, np.sin(half) / half)
    mid = yaw + dyaw / 2
    moved = np.stack(
        [
            x + chord * np.cos(mid),
            y + chord * np.sin(mid),
            (yaw + dyaw + np.pi) % (2 * np.pi) - np.pi,
        ],
        axis=-1,
    )
    return _separate(moved, sc.robot_values("chassis_radius"), sc)


def _separate(poses: np.ndarray, chassis: np.ndarray, sc: Scenario) -> np.ndarray:
    xy = poses[..., :2]
    n = xy.shape[-2]
    if n > 1:
        delta = xy[..., :, None, :] - xy[..., None, :, :]  # (E, R, R, 2)
        dist = np.linalg.norm(delta, axis=-1)
        reach = chassis[:, None] + chassis[None, :]
        overlap = np.where(np.eye(n, dtype=bool), 0.0, np.maximum(reach - dist, 0.0))
        direction = delta / np.maximum(dist, 1e-12)[..., None]
        xy = xy + (0.5 * overlap[..., None] * direction).sum(axis=-2)
    xy = contain(sc.museum, xy, chassis)
    return np.concatenate([xy, poses[..., 2:]], axis=-1)


class KinematicBackend(BatchBackend):
    name = "kinematic"
    capabilities = Capabilities(physical=False, twin=True, threads="process")

    def _place_robots(self, poses: np.ndarray) -> None:
        self._poses = poses.copy()

    def robot_poses(self) -> np.ndarray:
        return self._poses.copy()

    def _advance(self) -> None:
        self._poses = twin_step(self._poses, self.wheel_speeds, self.scenario)
