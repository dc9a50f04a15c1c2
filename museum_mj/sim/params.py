"""The parameters of robots, targets and controllers, with their units and defaults.

Frozen dataclasses, one per part of the museum; `museum_mj.sim.scenario.Scenario` holds one of
each and validates them. All quantities are SI (m, s, rad, rad/s, kg, N m).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RobotSpec:
    """Physical parameters of one differential-drive robot: the one documented place.

    The size is about twice an e-puck (0.0205 m wheels, 0.052 m track, 0.13 m/s), so that a
    robot crosses the 4 m museum in about 13 s and a 20000-step episode holds many encounters,
    while it stays small beside the 0.5 m sensing range.

    Attributes:
        wheel_radius: m.
        axle_length: distance between the two wheels' contact points (the track), m.
        max_wheel_speed: wheel angular speed limit, rad/s (10 rad/s gives 0.30 m/s top speed).
        chassis_radius: radius of the cylindrical chassis, the robot's footprint, m.
        chassis_mass: kg. wheel_mass: kg, each.
        wheel_friction: sliding friction coefficient of the wheel-floor pair (dimensionless).
        wheel_armature: reflected motor inertia of each wheel joint, kg m^2 (keeps small
            wheels stable, see MUJOCO-NOTES).
        motor_gain: velocity-servo gain kv, N m per rad/s.
        motor_torque_limit: N m; bounds acceleration below the traction limit.
        rgba: colour in videos and plots.
    """

    wheel_radius: float = 0.03
    axle_length: float = 0.10
    max_wheel_speed: float = 10.0
    chassis_radius: float = 0.065
    chassis_mass: float = 0.5
    wheel_mass: float = 0.05
    wheel_friction: float = 1.0
    wheel_armature: float = 0.001
    motor_gain: float = 0.05
    motor_torque_limit: float = 0.1
    rgba: tuple[float, float, float, float] = (0.2, 0.4, 0.8, 1.0)

    @property
    def max_speed(self) -> float:
        """Top forward speed, m/s."""
        return self.wheel_radius * self.max_wheel_speed


@dataclass(frozen=True)
class APFParams:
    """Artificial potential field profiles (CMOMMT-like, Parker 2002). Distances in m.

    Target attraction magnitude against distance d (times the attraction weight):
      -1 at d = 0 rising linearly to 0 at `target_too_close`   (do not drive into it),
       0 to +1 linearly up to `target_hold`,
      +1 from `target_hold` to `target_fade`,
      +1 falling linearly to 0 at the sensing range, as in CMOMMT: near the edge of its range
      a robot lets go easily, so a small repulsion from another robot can push it off a
      shared target, and how easily depends on its attraction weight.
    Robot repulsion: -`robot_repulsion_gain` up to `robot_repulsion_full`, rising linearly to
    0 at `robot_repulsion_range` (default: the sensing range, the farthest a robot is seen).
    Wall repulsion: the same shape with `wall_repulsion_full` and `wall_repulsion_range`,
    measured from the wall face.
    """

    target_too_close: float = 0.15
    target_hold: float = 0.25
    target_fade: float = 0.35
    robot_repulsion_full: float = 0.20
    robot_repulsion_range: float = 0.50
    robot_repulsion_gain: float = 1.0
    wall_repulsion_full: float = 0.10
    wall_repulsion_range: float = 0.30
    wall_repulsion_gain: float = 1.5


@dataclass(frozen=True)
class DriveParams:
    """The drive law from an APF vector to wheel speeds.

    Attributes:
        turn_gain: commanded yaw rate per rad of heading error, 1/s.
        min_force: APF magnitude below which the robot stops (dimensionless).
    """

    turn_gain: float = 4.0
    min_force: float = 0.05


@dataclass(frozen=True)
class WanderParams:
    """Search behaviour when no target is sensed.

    The robot keeps a desired heading relative to itself; each control step, with
    probability `turn_probability`, it draws a new one uniformly in [-pi, pi) and turns until
    it faces it (dead reckoning from its own commanded wheel speeds, no localization).
    """

    turn_probability: float = 0.01


@dataclass(frozen=True)
class AllAdjustParams:
    """All-adjust heuristic (Parker's A-CMOMMT weighting, as the paper's Section 5.1).

    Per control step in which a robot senses a target with another sensed robot within
    `robot_near_target` m of it, its attraction weight is multiplied by `decrease_ratio`
    (the paper's AWDR, 0.95), down to `min_weight`; in any other step it recovers by dividing
    by the same ratio, up to 1.0.
    """

    decrease_ratio: float = 0.95
    robot_near_target: float = 0.40
    min_weight: float = 0.05


@dataclass(frozen=True)
class LearningParams:
    """The paper's concurrent learner (Sections 4.2 and 5.2); the defaults are the paper's.

    Attributes:
        actions: the attraction weights to choose from.
        initial_value: every state-action value starts here.
        reward_track_target: Reward_TT, per step with a target in range.
        reward_near_robot: Reward_NR, per step with another robot 'nearby'.
        reward_state_change_targets, reward_state_change_robots: Reward_SC = (m-a)*first
            - (n-b)*second on a change of state.
        reselect_steps: N, steps without a state change after which the action is reselected.
        exploration: half-width of the uniform noise added to each value at selection.
        nearby: 'nearby' for Reward_NR, m (the paper leaves it open; default: within the
            robot-repulsion range, closer than merely sensed).
        max_count: sensed counts are clipped here to size the value table (states are
            (robots, targets) counts 0..max_count).
        credit: which value a step's reward increases (the paper leaves it open):
            "previous", the state and action in force during the step that earned it (a
            state change credits the action that led to it), or "current", the new state and
            the action selected in it.
    """

    actions: tuple[float, ...] = (0.5, 1.0, 1.5)
    initial_value: float = 10.0
    reward_track_target: float = 0.005
    reward_near_robot: float = -0.01
    reward_state_change_targets: float = 0.5
    reward_state_change_robots: float = 2.0
    reselect_steps: int = 100
    exploration: float = 1.0
    nearby: float = 0.40
    max_count: int = 8
    credit: str = "previous"


@dataclass(frozen=True)
class TargetParams:
    """Target motion: a random-heading walk reflecting off the walls (`museum_mj.sim.targets`).

    Attributes:
        speed: m/s, below the robots' top speed (0.30 m/s).
        heading_noise: heading diffusion, rad/sqrt(s): the heading takes a Gaussian step of
            `heading_noise * sqrt(dt)` each control step.
        radius: m, the visual size; targets keep this far from the walls.
    """

    speed: float = 0.10
    heading_noise: float = 0.6
    radius: float = 0.05
