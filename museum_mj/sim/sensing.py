"""The local 360 deg range sensor: what each robot perceives, in its own frame.

A robot senses every target, every other robot and every wall point within
`scenario.sensing_range` metres (centre to centre; for walls, the nearest point of each wall
face of the museum, `museum_mj.sim.arena.wall_segments`), boundary included, and tells them
apart by kind. An obstacle between a robot and a target or another robot hides it
(`museum_mj.sim.arena.line_of_sight`); walls hide nothing inside the museum. Readings are
relative positions in the robot's frame (x forward, y left), with a mask of what is in range.
Controllers receive only these: no global positions, no identities beyond the array slot, no
communication.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from museum_mj.sim.arena import blocked_by, nearest_wall_points, obstacle_frames
from museum_mj.sim.scenario import Scenario

WALLS = ("north", "south", "east", "west")  # the outer walls, first of every museum's faces


@dataclass(frozen=True)
class Readings:
    """Sensor readings of a batch of episodes. E episodes, R robots, M targets, W wall faces
    (4 in the paper's square).

    Attributes:
        target_xy: (E, R, M, 2) m, each target in each robot's frame.
        target_seen: (E, R, M) bool, within range.
        robot_xy: (E, R, R, 2) m, robot j in robot i's frame (diagonal: zero).
        robot_seen: (E, R, R) bool, within range (the diagonal is False).
        wall_xy: (E, R, W, 2) m, the nearest point of each wall face (north, south, east,
            west, then the obstacles' faces).
        wall_seen: (E, R, W) bool, within range.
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
        """All objects in one (E, R, M + R + W, 2) array, targets then robots then walls, and
        its (E, R, M + R + W) mask; `sense` builds the readings as views of these."""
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


def wall_points(poses: np.ndarray, sc: Scenario) -> np.ndarray:
    """(E, R, W, 2) world positions of each robot's nearest point on each wall face, m."""
    return nearest_wall_points(sc.museum, poses)


def occluded(poses: np.ndarray, targets: np.ndarray, sc: Scenario) -> tuple[np.ndarray, ...]:
    """(E, R, M) and (E, R, R) bool: an obstacle blocks robot r's view of target m, of
    robot j (tested from the lower-numbered robot of each pair, so seeing stays mutual)."""
    boxes = obstacle_frames(sc.museum)
    xy = poses[..., :2]
    n = xy.shape[1]
    hidden_targets = blocked_by(boxes, xy[:, :, None, :], targets[:, None, :, :])
    low = np.minimum.outer(np.arange(n), np.arange(n))
    high = np.maximum.outer(np.arange(n), np.arange(n))
    hidden_robots = blocked_by(boxes, xy[:, low], xy[:, high])
    return hidden_targets, hidden_robots


def sense(poses: np.ndarray, targets: np.ndarray, sc: Scenario) -> Readings:
    """Readings of robots at `poses` (E, R, 3) among `targets` (E, M, 2).

    Every object's offset is formed once in the world frame, in one (E, R, M + R + W, 2)
    array (targets, robots, walls): ranges come from world offsets, so |a - b| == |b - a|
    exactly and seeing is mutual even at the boundary; one rotation gives the robot frame.
    In a museum with obstacles, what an obstacle hides is not seen (`occluded`).
    """
    n_episodes, n_robots = poses.shape[:2]
    m = targets.shape[1]
    xy = poses[..., :2]
    walls = wall_points(poses, sc)
    offsets = np.empty((n_episodes, n_robots, m + n_robots + walls.shape[2], 2))
    offsets[:, :, :m] = targets[:, None, :, :] - xy[:, :, None, :]
    offsets[:, :, m : m + n_robots] = xy[:, None, :, :] - xy[:, :, None, :]
    offsets[:, :, m + n_robots :] = walls - xy[:, :, None, :]
    seen = np.hypot(offsets[..., 0], offsets[..., 1]) <= sc.sensing_range
    robots = slice(m, m + n_robots)
    seen[:, :, robots] &= ~np.eye(n_robots, dtype=bool)
    if len(sc.museum.obstacles()):
        hidden_targets, hidden_robots = occluded(poses, targets, sc)
        seen[:, :, :m] &= ~hidden_targets
        seen[:, :, robots] &= ~hidden_robots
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
