"""Target motion, seeded, shared by both backends.

The robots never see this module: they only sense targets within range. A motion model is any
object with `reset(generators, n_episodes) -> (E, M, 2)` and `step() -> (E, M, 2)` positions in
metres; `make_target_motion` builds the default, a random-heading walk reflecting off the walls.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from museum_mj.sim.scenario import Scenario
from museum_mj.sim.seeding import BlockNoise


class TargetMotion(Protocol):
    def reset(self, generators: Sequence[np.random.Generator]) -> np.ndarray: ...
    def step(self) -> np.ndarray: ...


class RandomHeadingWalk:
    """Constant speed, a heading that diffuses, specular reflection off the walls.

    Each control step of dt seconds the heading takes a Gaussian step of standard deviation
    `heading_noise * sqrt(dt)` rad and the target moves `speed * dt` m; a target crossing the
    bound `half_size - radius` is mirrored back inside and its heading reflected.
    """

    def __init__(self, sc: Scenario):
        self.n_targets = sc.n_targets
        self.speed = sc.targets.speed
        self.dt = sc.control_dt
        self.sigma = sc.targets.heading_noise * np.sqrt(sc.control_dt)
        self.bound = sc.half_size - sc.targets.radius
        self.position = np.zeros((0, sc.n_targets, 2))
        self.heading = np.zeros((0, sc.n_targets))
        self._noise: BlockNoise | None = None

    def reset(self, generators: Sequence[np.random.Generator]) -> np.ndarray:
        """Uniform start positions and headings; returns (E, M, 2) positions, m."""
        m = self.n_targets
        start = np.stack([g.random((m, 3)) for g in generators])
        self.position = (start[..., :2] * 2 - 1) * self.bound
        self.heading = start[..., 2] * 2 * np.pi - np.pi
        self._noise = BlockNoise(generators, (m,), normal=True)
        return self.position.copy()

    def step(self) -> np.ndarray:
        """Advance one control step; returns (E, M, 2) positions, m."""
        assert self._noise is not None, "reset() first"
        self.heading += self.sigma * self._noise.next()
        velocity = self.speed * np.stack([np.cos(self.heading), np.sin(self.heading)], axis=-1)
        p = self.position + velocity * self.dt
        b = self.bound
        over_x = np.abs(p[..., 0]) > b
        over_y = np.abs(p[..., 1]) > b
        p[..., 0] = np.where(over_x, np.sign(p[..., 0]) * 2 * b - p[..., 0], p[..., 0])
        p[..., 1] = np.where(over_y, np.sign(p[..., 1]) * 2 * b - p[..., 1], p[..., 1])
        self.heading = np.where(over_x, np.pi - self.heading, self.heading)
        self.heading = np.where(over_y, -self.heading, self.heading)
        self.heading = (self.heading + np.pi) % (2 * np.pi) - np.pi
        self.position = p
        return p.copy()


def make_target_motion(sc: Scenario) -> TargetMotion:
    """The default target motion model of a scenario."""
    return RandomHeadingWalk(sc)
