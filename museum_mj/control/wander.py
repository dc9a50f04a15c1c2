"""Search behaviour when no target is sensed (parameters in `params.WanderParams`).

Each robot keeps a desired heading psi relative to itself. Every control step, with
probability `turn_probability`, it draws a new psi uniformly in [-pi, pi); between draws psi
is reduced by the robot's own commanded rotation (dead reckoning, no localization), so the
robot turns until it faces the chosen direction and then drives straight. The wander vector is
the unit vector at psi; while a target is sensed psi is reset to 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from museum_mj.sim.scenario import WanderParams
from museum_mj.sim.seeding import BlockNoise


class Wander:
    def __init__(
        self,
        n_episodes: int,
        n_robots: int,
        p: WanderParams,
        generators: Sequence[np.random.Generator],
    ):
        self.p = p
        self.heading = np.zeros((n_episodes, n_robots))
        self._noise = BlockNoise(generators, (n_robots, 2))

    def vector(self, searching: np.ndarray) -> np.ndarray:
        """(E, R, 2) unit wander vectors in the robot frame; zero where not `searching`."""
        u = self._noise.next()
        redraw = u[..., 0] < self.p.turn_probability
        self.heading = np.where(redraw, u[..., 1] * 2 * np.pi - np.pi, self.heading)
        self.heading = np.where(searching, self.heading, 0.0)
        vec = np.stack([np.cos(self.heading), np.sin(self.heading)], axis=-1)
        return np.where(searching[..., None], vec, 0.0)

    def turned(self, yaw_rate: np.ndarray, dt: float) -> None:
        """Dead-reckon the commanded rotation (E, R) rad/s over dt s into the desired heading."""
        self.heading = (self.heading - yaw_rate * dt + np.pi) % (2 * np.pi) - np.pi
