"""Controllers: weight policy -> APF vector -> drive law -> wheel speeds, for a batch.

`Controller.act(readings)` is the whole decision of every robot in every episode of a batch,
from its local readings only. A weight policy's (E, R) `weights` scale every sensed target's
attraction; a policy may also offer `target_weights`, (E, R, M) one weight per robot and
target (the all-adjust heuristic with scope "target"), which the APF then uses instead.
Every value the policy hands over is checked on receipt (`museum_mj.control.policy_values`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from museum_mj.control.apf import APFForces, apf_forces
from museum_mj.control.drive import drive
from museum_mj.control.policy_values import PolicyError, calling_policy, checked_weights
from museum_mj.control.wander import Wander
from museum_mj.control.weighting import MODES, POLICIES, make_policy, policy_class
from museum_mj.sim.diffdrive import wheels_to_body
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.seeding import EpisodeStreams
from museum_mj.sim.sensing import Readings


class Controller:
    """Every robot's controller for a batch of episodes of one scenario."""

    def __init__(
        self,
        mode: str,
        sc: Scenario,
        streams: Sequence[EpisodeStreams],
        seeds: Sequence[int] | None = None,
    ):
        """Args:
        seeds: the episodes' seeds, named in a PolicyError (default: 0, 1, ...).
        """
        self.sc = sc
        self.mode = mode
        self.seeds = list(range(len(streams))) if seeds is None else list(seeds)
        self.step = -1  # the control step being decided; -1 before the first
        with calling_policy(mode, "the constructor", self.seeds, self.step):
            self.policy = make_policy(mode, sc, [s.learner for s in streams])
        self._weights = self._checked(getattr(self.policy, "weights", None), "weights")
        self.wander = Wander(len(streams), sc.n_robots, sc.wander, [s.wander for s in streams])
        self.wheel_radius = sc.robot_values("wheel_radius")
        self.axle_length = sc.robot_values("axle_length")
        self.max_wheel_speed = sc.robot_values("max_wheel_speed")
        self.forces: APFForces | None = None

    @property
    def weights(self) -> np.ndarray:
        """(E, R) attraction weights in force (what the policy's last `update` returned)."""
        return self._weights

    def _checked(self, value: object, what: str, targets: bool = False) -> np.ndarray:
        shape = (len(self.seeds), self.sc.n_robots) + ((self.sc.n_targets,) if targets else ())
        return checked_weights(value, what, shape, self.mode, self.seeds, self.step)

    def act(self, readings: Readings) -> np.ndarray:
        """(E, R, 2) left/right wheel speeds, rad/s, from (E, R, ...) readings.

        Raises:
            PolicyError: the policy raised, or its weights are unusable (see policy_values).
        """
        self.step += 1
        with calling_policy(self.mode, "update()", self.seeds, self.step):
            self._weights = self._checked(self.policy.update(readings), "update() weights")
            # a policy with per-target weights offers them as (E, R, M) `target_weights`
            per_target = getattr(self.policy, "target_weights", None)
        attraction = (
            self._weights
            if per_target is None
            else self._checked(per_target, "target_weights", targets=True)
        )
        self.forces = apf_forces(readings, attraction, self.sc.apf, self.sc.sensing_range)
        searching = ~readings.target_seen.any(axis=-1)
        wander = self.wander.vector(searching)
        if self.sc.wander.strength != 1.0:
            wander = wander * self.sc.wander.strength
        force = self.forces.total + wander
        wheels = drive(
            force, self.sc.drive, self.wheel_radius, self.axle_length, self.max_wheel_speed
        )
        _, yaw_rate = wheels_to_body(wheels, self.wheel_radius, self.axle_length)
        self.wander.turned(yaw_rate, self.sc.control_dt)
        return wheels


__all__ = ["MODES", "POLICIES", "Controller", "PolicyError", "make_policy", "policy_class"]
