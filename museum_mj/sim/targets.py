"""Target motion, seeded, shared by both backends.

The robots never see this module: they only sense targets within range. A motion model is any
object with `reset(generators, n_episodes) -> (E, M, 2)` and `step() -> (E, M, 2)` positions in
metres; `make_target_motion` builds the default, a random-heading walk reflecting off the walls.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from museum_mj.sim.arena import free, obstacle_array, reflect_targets
from museum_mj.sim.errors import ConfigError
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.seeding import BlockNoise

_START_TRIES = 1000  # draws of a target's start before its museum is called full


class TargetMotion(Protocol):
    def reset(self, generators: Sequence[np.random.Generator]) -> np.ndarray: ...
    def step(self) -> np.ndarray: ...


class RandomHeadingWalk:
    """Constant speed, a heading that diffuses, specular reflection off the walls.

    Each control step of dt seconds the heading takes a Gaussian step of standard deviation
    `heading_noise * sqrt(dt)` rad and the target moves `speed * dt` m; a target crossing the
    bound `half - radius` of either axis is mirrored back inside and its heading reflected;
    one whose disc would enter an obstacle stays and turns as reflected off it
    (`museum_mj.sim.arena.reflect_targets`). Targets start uniformly in the museum's free
    space (`start_uniforms`).
    """

    def __init__(self, sc: Scenario):
        self.n_targets = sc.n_targets
        self.speed = sc.targets.speed
        self.dt = sc.control_dt
        self.sigma = sc.targets.heading_noise * np.sqrt(sc.control_dt)
        self.bound = np.array(sc.museum.half) - sc.targets.radius  # (2,) m, x and y
        self.scenario = sc
        self.obstacles = len(obstacle_array(sc.museum)) > 0
        self.position = np.zeros((0, sc.n_targets, 2))
        self.heading = np.zeros((0, sc.n_targets))
        self._noise: BlockNoise | None = None

    def reset(self, generators: Sequence[np.random.Generator]) -> np.ndarray:
        """Uniform start positions and headings; returns (E, M, 2) positions, m."""
        start = np.stack([start_uniforms(self.scenario, g) for g in generators])
        self.position = (start[..., :2] * 2 - 1) * self.bound
        self.heading = start[..., 2] * 2 * np.pi - np.pi
        self._noise = BlockNoise(generators, (self.n_targets,), normal=True)
        return self.position.copy()

    def step(self) -> np.ndarray:
        """Advance one control step; returns (E, M, 2) positions, m."""
        assert self._noise is not None, "reset() first"
        self.heading += self.sigma * self._noise.next()
        velocity = self.speed * np.stack([np.cos(self.heading), np.sin(self.heading)], axis=-1)
        p = self.position + velocity * self.dt
        bx, by = self.bound
        over_x = np.abs(p[..., 0]) > bx
        over_y = np.abs(p[..., 1]) > by
        p[..., 0] = np.where(over_x, np.sign(p[..., 0]) * 2 * bx - p[..., 0], p[..., 0])
        p[..., 1] = np.where(over_y, np.sign(p[..., 1]) * 2 * by - p[..., 1], p[..., 1])
        self.heading = np.where(over_x, np.pi - self.heading, self.heading)
        self.heading = np.where(over_y, -self.heading, self.heading)
        if self.obstacles:
            sc = self.scenario
            p, self.heading = reflect_targets(sc.museum, self.position, p, self.heading,
                                              sc.targets.radius)  # fmt: skip
        self.heading = (self.heading + np.pi) % (2 * np.pi) - np.pi
        self.position = p
        return p.copy()


def start_uniforms(sc: Scenario, generator: np.random.Generator) -> np.ndarray:
    """(M, 3) uniforms of a target start, x, y in [0, 1) across the museum (position
    (2 u - 1) * (half - radius)) and the heading: `generator.random((M, 3))`, drawn again
    while a target's disc would touch an obstacle (never in a museum without any)."""
    start = generator.random((sc.n_targets, 3))
    if not len(obstacle_array(sc.museum)):
        return start
    bound = np.array(sc.museum.half) - sc.targets.radius
    for _ in range(_START_TRIES):
        ok = free(sc.museum, (start[:, :2] * 2 - 1) * bound, sc.targets.radius)
        if ok.all():
            return start
        start[~ok] = generator.random((int((~ok).sum()), 3))
    raise ConfigError(f"targets: no free start found in {_START_TRIES} draws; is the museum full?")


def make_target_motion(sc: Scenario) -> TargetMotion:
    """The default target motion model of a scenario."""
    return RandomHeadingWalk(sc)
