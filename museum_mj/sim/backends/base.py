"""What both backends share: the batch layout, seeding, start poses, targets.

A backend steps a batch of E episodes of one scenario; every state array has a leading
episode axis. `Sim` is the single-episode view (a batch of one) with the public API of the
README. Subclasses implement `_place_robots`, `_advance` and `robot_poses`, and declare their
`name` and `capabilities` (`museum_mj.sim.backend_table`, where each backend is registered).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import numpy as np

from museum_mj.sim.backend_table import Capabilities
from museum_mj.sim.diffdrive import saturate
from museum_mj.sim.errors import SimulationDiverged as SimulationDiverged  # for the backends
from museum_mj.sim.limits import check_memory
from museum_mj.sim.scenario import ConfigError, Scenario
from museum_mj.sim.seeding import EpisodeStreams, episode_streams
from museum_mj.sim.sensing import Readings, sense
from museum_mj.sim.targets import make_target_motion
from museum_mj.sim.world import check_start_poses, start_poses


def _as_seeds(seeds: int | Sequence[int]) -> list[int]:
    return [seeds] if isinstance(seeds, int | np.integer) else list(seeds)


class BatchBackend:
    """E episodes of one scenario stepped together. Arrays are (E, R, ...) or (E, M, ...)."""

    name = "base"
    capabilities: ClassVar[Capabilities]  # declared by each backend, as registered

    def __init__(self, scenario: Scenario, seeds: int | Sequence[int] = 0):
        self.scenario = scenario
        self.seeds = _as_seeds(seeds)
        self.n_episodes = len(self.seeds)
        if self.n_episodes < 1:
            raise ValueError("seeds: need at least one episode seed")
        check_memory(scenario, self.n_episodes)
        sc = scenario
        self.wheel_radius = sc.robot_values("wheel_radius")
        self.axle_length = sc.robot_values("axle_length")
        self.max_wheel_speed = sc.robot_values("max_wheel_speed")
        self.chassis_radius = sc.robot_values("chassis_radius")
        self._targets = make_target_motion(sc)
        self._target_positions = np.zeros((self.n_episodes, sc.n_targets, 2))
        self.wheel_speeds = np.zeros((self.n_episodes, sc.n_robots, 2))
        self.streams: list[EpisodeStreams] = []
        self.step_count = 0
        self.reset(self.seeds)

    @property
    def time(self) -> float:
        """Simulated time since reset, s."""
        return self.step_count * self.scenario.control_dt

    def reset(
        self, seeds: int | Sequence[int] | None = None, robot_poses: np.ndarray | None = None
    ) -> None:
        """Start new episodes: start poses and target motion drawn from each episode's seed.

        Args:
            seeds: one per episode (default: the current ones).
            robot_poses: optional explicit start, (E, R, 3) x [m], y [m], yaw [rad].
        """
        sc = self.scenario
        if robot_poses is not None:  # refused before anything changes
            check_start_poses(sc, robot_poses)
            robot_poses = np.asarray(robot_poses, dtype=float)
            if len(robot_poses) != self.n_episodes:
                raise ConfigError(
                    f"robot_poses: expected shape {(self.n_episodes, sc.n_robots, 3)}, "
                    f"got {robot_poses.shape}"
                )
        if seeds is not None:
            seeds = _as_seeds(seeds)
            if len(seeds) != self.n_episodes:
                raise ValueError(f"seeds: need {self.n_episodes} seeds, got {len(seeds)}")
        streams = [episode_streams(s) for s in (self.seeds if seeds is None else seeds)]
        self.seeds = self.seeds if seeds is None else seeds  # only once every check passed
        self.streams = streams
        if robot_poses is None:  # the start stream serves nothing else: explicit poses skip it
            robot_poses = np.stack([start_poses(sc, st.start) for st in self.streams])
        self._target_positions = self._targets.reset([st.targets for st in self.streams])
        self.wheel_speeds[:] = 0.0
        self.step_count = 0
        self._place_robots(robot_poses)

    def set_wheel_speeds(self, wheel_speeds: np.ndarray) -> None:
        """Command (E, R, 2) left/right wheel angular speeds, rad/s (saturated, ratio kept)."""
        w = np.asarray(wheel_speeds, dtype=float)
        if w.shape != self.wheel_speeds.shape:
            raise ValueError(
                f"wheel_speeds: expected shape {self.wheel_speeds.shape}, got {w.shape}"
            )
        if not np.all(np.isfinite(w)):
            raise ValueError("wheel_speeds: must be finite")
        self.wheel_speeds = saturate(w, self.max_wheel_speed)

    def step(self) -> None:
        """Advance every episode by one control step of `scenario.control_dt` s."""
        self.step_with(self.wheel_speeds, self._targets.step())

    def step_with(self, wheel_speeds: np.ndarray, target_positions: np.ndarray) -> None:
        """`step` with wheel speeds (E, R, 2) rad/s already saturated and the targets already
        moved to (E, M, 2) m by the caller: the compiled engine, which walks them itself."""
        self.wheel_speeds = wheel_speeds
        self._target_positions = target_positions
        self._advance()
        self.step_count += 1

    def target_positions(self) -> np.ndarray:
        """(E, M, 2) target positions, m."""
        return self._target_positions.copy()

    def sense(self) -> Readings:
        """Each robot's local readings (see `museum_mj.sim.sensing`)."""
        return sense(self.robot_poses(), self._target_positions, self.scenario)

    def robot_poses(self) -> np.ndarray:
        """(E, R, 3): x [m], y [m], yaw [rad] in the world frame."""
        raise NotImplementedError

    def robot_tilt(self) -> np.ndarray:
        """(E, R) angle between each chassis' up axis and the world's, rad."""
        return np.zeros((self.n_episodes, self.scenario.n_robots))

    def chassis_velocity(self) -> np.ndarray:
        """(E, R, 3): forward speed [m/s] and lateral speed [m/s] in the robot frame, yaw rate
        [rad/s], for a backend whose `capabilities.chassis_velocity` says it has them."""
        raise NotImplementedError(
            f"backend {self.name!r} has no chassis velocities (capabilities.chassis_velocity)"
        )

    def _place_robots(self, poses: np.ndarray) -> None:
        raise NotImplementedError

    def _advance(self) -> None:
        raise NotImplementedError


class Sim:
    """One episode: the single-episode view of a batch of one, with (R, ...) arrays."""

    def __init__(self, batch: BatchBackend):
        if batch.n_episodes != 1:
            raise ValueError("Sim views a batch of exactly one episode")
        self.batch = batch
        self.scenario = batch.scenario

    @property
    def time(self) -> float:
        return self.batch.time

    def reset(self, seed: int | None = None, robot_poses: np.ndarray | None = None) -> None:
        """New random start from `seed`, or the explicit (R, 3) `robot_poses`."""
        poses = None if robot_poses is None else [robot_poses]
        self.batch.reset(None if seed is None else [seed], poses)

    def set_wheel_speeds(self, wheel_speeds: np.ndarray) -> None:
        """(R, 2) left/right wheel angular speeds, rad/s."""
        self.batch.set_wheel_speeds(np.asarray(wheel_speeds, dtype=float)[None])

    def step(self) -> None:
        self.batch.step()

    def robot_poses(self) -> np.ndarray:
        """(R, 3): x [m], y [m], yaw [rad]."""
        return self.batch.robot_poses()[0]

    def target_positions(self) -> np.ndarray:
        """(M, 2) m."""
        return self.batch.target_positions()[0]

    def robot_tilt(self) -> np.ndarray:
        """(R,) rad."""
        return self.batch.robot_tilt()[0]

    def sense(self) -> Readings:
        """Readings of this episode (arrays keep a leading episode axis of length 1)."""
        return self.batch.sense()
