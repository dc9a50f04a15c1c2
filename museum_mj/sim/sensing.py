"""The local 360 deg range sensor: what each robot perceives, in its own frame.

A robot senses every target, every other robot and every wall point within
`scenario.sensing_range` metres (centre to centre; for walls, the nearest point of each wall
face), boundary included, and tells them apart by kind. Readings are relative positions in
the robot's frame (x forward, y left), with a mask of what is in range. Controllers receive
only these: no global positions, no identities beyond the array slot, no communication.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from museum_mj.sim.scenario import Scenario

WALLS = ("north", "south", "east", "west")


@dataclass(frozen=True)
class Readings:
    """Sensor readings of a batch of episodes. E episodes, R robots, M targets, 4 walls.

    Attributes:
        target_xy: (E, R, M, 2) m, each target in each robot's frame.
        target_seen: (E, R, M) bool, within range.
        robot_xy: (E, R, R, 2) m, robot j in robot i's frame (diagonal: zero).
        robot_seen: (E, R, R) bool, within range (the diagonal is False).
        wall_xy: (E, R, 4, 2) m, the nearest point of each wall face (north, south, east, west).
        wall_seen: (E, R, 4) bool, within range.
    Positions of unseen objects are zeroed: a controller cannot read what it cannot sense.
    Readings are immutable (those from `sense` are read-only views of one buffer).
    """

    target_xy: np.ndarray
    target_seen: np.ndarray
    robot_xy: np.ndarray
    robot_seen: np.ndarray
    wall_xy: np.ndarray
    wall_seen: np.ndarray

    @property
    def n_targets_seen(self) -> np.ndarray:
        """(E, R) int: targets in range."""
        return self.target_seen.sum(axis=-1)

    @property
    def n_robots_seen(self) -> np.ndarray:
        """(E, R) int: other robots in range."""
        return self.robot_seen.sum(axis=-1)

    def stacked(self) -> tuple[np.ndarray, np.ndarray]:
        """All objects in one (E, R, M + R + 4, 2) array, targets then robots then walls, and
        its (E, R, M + R + 4) mask; `sense` builds the readings as views of these."""
        cached = self.__dict__.get("_stacked")
        if cached is None:
            cached = (
                np.concatenate([self.target_xy, self.robot_xy, self.wall_xy], axis=-2),
                np.concatenate([self.target_seen, self.robot_seen, self.wall_seen], axis=-1),
            )
            object.__setattr__(self, "_stacked", cached)
        return cached


def _rotate_into(delta: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """World-frame offsets (E, R, K, 2) from each robot, expressed in its frame."""
    c = np.cos(poses[..., 2])[..., None]
    s = np.sin(poses[..., 2])[..., None]
    dx, dy = delta[..., 0], delta[..., 1]
    out = np.empty(delta.shape)
    out[..., 0] = c * dx + s * dy
    out[..., 1] = c * dy - s * dx
    return out


def to_robot_frame(points: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """World points (E, K, 2) seen from each robot (E, R, 3): returns (E, R, K, 2), m."""
    return _rotate_into(points[:, None, :, :] - poses[:, :, None, :2], poses)


def wall_points(poses: np.ndarray, half_size: float) -> np.ndarray:
    """(E, R, 4, 2) world positions of each robot's nearest point on each wall face, m."""
    x, y = poses[..., 0], poses[..., 1]
    h = np.full_like(x, half_size)
    return np.stack(
        [np.stack([x, h], -1), np.stack([x, -h], -1), np.stack([h, y], -1), np.stack([-h, y], -1)],
        axis=-2,
    )


def sense(poses: np.ndarray, targets: np.ndarray, sc: Scenario) -> Readings:
    """Readings of robots at `poses` (E, R, 3) among `targets` (E, M, 2).

    Every object's offset is formed once in the world frame, in one (E, R, M + R + 4, 2)
    array (targets, robots, walls): ranges come from world offsets, so |a - b| == |b - a|
    exactly and seeing is mutual even at the boundary; one rotation gives the robot frame.
    """
    n_episodes, n_robots = poses.shape[:2]
    m = targets.shape[1]
    xy = poses[..., :2]
    offsets = np.empty((n_episodes, n_robots, m + n_robots + 4, 2))
    offsets[:, :, :m] = targets[:, None, :, :] - xy[:, :, None, :]
    offsets[:, :, m : m + n_robots] = xy[:, None, :, :] - xy[:, :, None, :]
    offsets[:, :, m + n_robots :] = wall_points(poses, sc.half_size) - xy[:, :, None, :]
    seen = np.hypot(offsets[..., 0], offsets[..., 1]) <= sc.sensing_range
    robots = slice(m, m + n_robots)
    seen[:, :, robots] &= ~np.eye(n_robots, dtype=bool)
    local = _rotate_into(offsets, poses)
    local[~seen] = 0.0
    walls = slice(m + n_robots, None)
    readings = Readings(
        local[:, :, :m],
        seen[:, :, :m],
        local[:, :, robots],
        seen[:, :, robots],
        local[:, :, walls],
        seen[:, :, walls],
    )
    local.flags.writeable = False  # readings are immutable: the views share these buffers
    seen.flags.writeable = False
    object.__setattr__(readings, "_stacked", (local, seen))
    return readings
