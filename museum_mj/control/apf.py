"""Artificial potential fields in the robot's frame, after Parker's CMOMMT.

Force profiles (magnitude against distance d, m; parameters in `params.APFParams`):

- target attraction, times the robot's attraction weight (one per robot, or one per robot and
  target): -1 at d = 0 rising linearly to 0 at
  `target_too_close`, then to +1 at `target_hold`, +1 out to `target_fade`, then falling
  linearly to 0 at the sensing range. A tracked target is held between `target_too_close` and
  the sensing range instead of being driven into, and a robot near the edge of its range lets
  go under a repulsion that a higher attraction weight would resist.
- robot repulsion: `robot_repulsion_gain` at d <= `robot_repulsion_full`, falling linearly to 0
  at `robot_repulsion_range` (by default the sensing range).
- wall repulsion: the same shape with the `wall_repulsion_*` parameters, d from the wall face.

The shapes are an open choice (the paper gives none: "map the targets as attractive force
sources and map the robots and obstacles as repulsive force sources; then, let the robot move
under the vector sum of the attractive and repulsive forces"); these follow Parker's CMOMMT.
Vectors point along the unit direction to the object (attraction) or away from it
(repulsion); contributions add. All arrays are (E, R, ...) as in `museum_mj.sim.sensing.Readings`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from museum_mj.sim.scenario import APFParams
from museum_mj.sim.sensing import Readings


# The profiles are piecewise linear: one np.interp each (knots in m, values dimensionless).
def target_attraction_profile(d: np.ndarray, p: APFParams, sensing_range: float) -> np.ndarray:
    """Signed attraction magnitude (dimensionless) at distance d [m]; negative repels."""
    if p.target_fade >= sensing_range:  # flat to the edge of the sensor
        knots = (0.0, p.target_too_close, p.target_hold, sensing_range)
        return np.interp(d, knots, (-1.0, 0.0, 1.0, 1.0))
    knots = (0.0, p.target_too_close, p.target_hold, p.target_fade, sensing_range)
    return np.interp(d, knots, (-1.0, 0.0, 1.0, 1.0, 0.0))


def repulsion_profile(d: np.ndarray, full: float, reach: float, gain: float) -> np.ndarray:
    """Repulsion magnitude (>= 0): `gain` up to `full` m, linearly to 0 at `reach` m."""
    return np.interp(d, (full, reach), (gain, 0.0))


@dataclass(frozen=True)
class APFForces:
    """The parts of the APF vector, each (E, R, 2) in the robot frame (dimensionless)."""

    attraction: np.ndarray
    robot_repulsion: np.ndarray
    wall_repulsion: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.attraction + self.robot_repulsion + self.wall_repulsion


def apf_forces(
    readings: Readings, attraction_weight: np.ndarray, p: APFParams, sensing_range: float
) -> APFForces:
    """APF vector parts for every robot from its own readings.

    Args:
        readings: local sensing, (E, R, ...).
        attraction_weight: (E, R) weight on every target's attraction, or (E, R, M) one
            weight per target, indexed like `readings.target_xy` (slot m is target m for
            every robot), so a per-target weight follows the same target.
    """
    xy, seen = readings.stacked()  # (E, R, K, 2), (E, R, K)
    m, n = readings.target_seen.shape[-1], readings.robot_seen.shape[-1]
    d = np.hypot(xy[..., 0], xy[..., 1])
    magnitude = np.empty(d.shape)
    magnitude[..., :m] = target_attraction_profile(d[..., :m], p, sensing_range)
    weight = np.asarray(attraction_weight)
    if weight.shape == d.shape[:-1]:  # (E, R): one weight per robot
        weight = weight[..., None]
    elif weight.shape != d[..., :m].shape:
        raise ValueError(
            f"attraction_weight: expected shape {d.shape[:-1]} or {d[..., :m].shape}, "
            f"got {weight.shape}"
        )
    magnitude[..., :m] *= weight
    magnitude[..., m : m + n] = -repulsion_profile(
        d[..., m : m + n], p.robot_repulsion_full, p.robot_repulsion_range, p.robot_repulsion_gain
    )
    magnitude[..., m + n :] = -repulsion_profile(
        d[..., m + n :], p.wall_repulsion_full, p.wall_repulsion_range, p.wall_repulsion_gain
    )
    magnitude[~seen] = 0.0
    # each object pulls (or pushes) along its unit direction
    vectors = xy * (magnitude / np.maximum(d, 1e-9))[..., None]
    return APFForces(
        vectors[..., :m, :].sum(axis=-2),
        vectors[..., m : m + n, :].sum(axis=-2),
        vectors[..., m + n :, :].sum(axis=-2),
    )
