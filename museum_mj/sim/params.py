"""The parameters of robots, targets and controllers, with their units and defaults.

Frozen dataclasses, one per part of the museum; `museum_mj.sim.scenario.Scenario` holds one of
each and validates them. All quantities are SI (m, s, rad, rad/s, kg, N m).
"""

from __future__ import annotations

from dataclasses import dataclass


class Followed(float):
    """A value that follows another parameter, not one given: the sensing range (in
    `apf.robot_repulsion_range`, `apf.target_fade`, `all_adjust.robot_near_target`,
    `learning.nearby`) or the drive's force saturation (`wander.strength`), wherever their
    default None was left. `Scenario` derives it afresh each time it is built, so the
    parameter it follows is the value's one home: `dataclasses.replace(sc, sensing_range=0.7)`
    moves every followed value with it, while a value given explicitly stays. It is a float
    everywhere else (arithmetic, JSON, fingerprints)."""

    __slots__ = ()


@dataclass(frozen=True)
class RobotSpec:
    """Physical parameters of one differential-drive robot: the one documented place.

    The size is about twice an e-puck (0.0205 m wheels, 0.052 m track, 0.13 m/s), so that a
    robot crosses the 4 m museum in about 13 s and a 20000-step episode holds many encounters,
    while it stays small beside the 0.5 m sensing range.

    The configuration refuses a robot that is not a small wheeled robot (limits in
    `museum_mj.sim.scenario`): every size, mass and speed must be positive; the wheel smaller
    than the chassis (wheel_radius < chassis_radius) and inside it (axle_length / 2 <
    chassis_radius); chassis_radius <= 1 m; chassis and wheel masses <= 100 kg each; top speed
    wheel_radius * max_wheel_speed <= 2 m/s (fast robot of a heterogeneous group included).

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

    An open choice: the paper says only "map the targets as attractive force sources and map
    the robots and obstacles as repulsive force sources; then, let the robot move under the
    vector sum of the attractive and repulsive forces" and gives no shapes or ranges. The
    shapes below follow Parker's CMOMMT; every knot is a parameter.

    Target attraction magnitude against distance d (times the attraction weight):
      -1 at d = 0 rising linearly to 0 at `target_too_close`   (do not drive into it),
       0 to +1 linearly up to `target_hold`,
      +1 from `target_hold` to `target_fade`,
      +1 falling linearly to 0 at the sensing range when `target_fade` is below it.
    `target_fade` None (the default) means the sensing range: the attraction stays at +1 to
    the edge of the sensor, as Parker's A-CMOMMT draws it (its attraction falls off only
    beyond the sensing range, in a predictive-tracking zone that robots with no localization
    cannot use). museum_mj 0.1 faded from 0.35 m, an own modelling choice that lets a robot
    at the edge of its range let go more easily.
    Robot repulsion: -`robot_repulsion_gain` up to `robot_repulsion_full`, rising linearly to
    0 at `robot_repulsion_range`. None (the default) means the scenario's sensing range (the
    farthest a robot is seen); `Scenario` stores the resolved value. The old fixed value
    was 0.50 m, equal to the default sensing range.
    Wall repulsion: the same shape with `wall_repulsion_full` and `wall_repulsion_range`,
    measured from the wall face.
    """

    target_too_close: float = 0.15
    target_hold: float = 0.25
    target_fade: float | None = None
    robot_repulsion_full: float = 0.20
    robot_repulsion_range: float | None = None
    robot_repulsion_gain: float = 1.0
    wall_repulsion_full: float = 0.10
    wall_repulsion_range: float = 0.30
    wall_repulsion_gain: float = 1.5


@dataclass(frozen=True)
class DriveParams:
    """The drive law from an APF vector to wheel speeds.

    Forward speed v = v_max * min(|F| / force_saturation, 1) * max(cos phi, 0), yaw rate
    turn_gain * phi, standstill below `min_force` (see `museum_mj.control.drive`).

    `force_saturation` is an open choice. The paper: "let the robot move under the vector sum
    of the attractive and repulsive forces", and "this weight of the attractive forces
    represents the preference that a robot tracks targets. If the weight value is high, the
    robot is likely to keep tracking detected targets; if the weight value is low, the robot
    is likely to leave detected targets". For the learner's weights {0.5, 1.0, 1.5} to drive
    differently the speed must not saturate below the largest weighted pull: the default 1.5
    is the largest action weight times the peak attraction (1.0), so weight 1.5 drives a
    robot towards its target faster than weight 1.0. The old law saturated at |F| = 1.0,
    where weights 1.0 and 1.5 both give full speed on the attraction plateau.

    Attributes:
        turn_gain: commanded yaw rate per rad of heading error, 1/s.
        min_force: APF magnitude below which the robot stops (dimensionless).
        force_saturation: APF magnitude at and above which the robot drives at full speed
            (dimensionless, > 0).
    """

    turn_gain: float = 4.0
    min_force: float = 0.05
    force_saturation: float = 1.5


@dataclass(frozen=True)
class WanderParams:
    """Search behaviour when no target is sensed.

    The robot keeps a desired heading relative to itself; each control step, with
    probability `turn_probability`, it draws a new one uniformly in [-pi, pi) and turns until
    it faces it (dead reckoning from its own commanded wheel speeds, no localization).
    The wander vector has magnitude `strength` (dimensionless, as an APF force). Under the
    drive law a searching robot in the open drives at v_max * min(strength /
    drive.force_saturation, 1). Default None: `drive.force_saturation`, so robots search at
    top speed under any saturation (the paper does not describe its search; museum_mj 0.1
    searched at top speed).
    """

    turn_probability: float = 0.01
    strength: float | None = None


ALL_ADJUST_RULES = ("per-encounter", "per-step")
ALL_ADJUST_SCOPES = ("target", "robot")
ALL_ADJUST_RECOVERIES = ("on-loss", "per-step")


@dataclass(frozen=True)
class AllAdjustParams:
    """All-adjust heuristic (the paper's Section 5.1, after Parker's A-CMOMMT weighting).

    The paper: "if a robot detects a target and finds that some other robots are near to that
    target, it will decrease the weight of the attractive force to the target", with the
    All-adjust Weight Decrease Ratio "AWDR is 0.95", and "the performance of the heuristic
    controller is highly dependent to the value of weight decrease ratio". How often the
    weight decreases, what it belongs to, how it comes back and what "near" means are open;
    each is a parameter (`museum_mj.control.all_adjust` implements them).

    A robot is *crowded on* a sensed target when another robot it senses lies within
    `robot_near_target` m of that target. An *encounter* is a maximal run of consecutive
    control steps in which the robot is crowded on that target.

    Attributes:
        decrease_ratio: the AWDR, in (0, 1): a decrease multiplies the weight by it.
        rule: when the weight decreases. "per-encounter" (default): once, at the first step of
            each encounter ("if a robot detects a target and finds that some other robots are
            near ... it will decrease" read as an event). "per-step": at every crowded step.
        scope: what a weight belongs to. "target" (default): one weight per (robot, target),
            "the weight of the attractive force to the target", as Parker's A-CMOMMT weights
            are per target; each sensed target's attraction is scaled by its own weight.
            "robot": one weight per robot, on all its targets (crowded on any target counts).
        recovery: how a decreased weight returns to 1.0. "on-loss" (default): the weight on a
            target is reset to 1.0 when that target is no longer in range (scope robot: when
            no target is in range). "per-step": divided by `decrease_ratio` in every step that
            is not crowded, up to 1.0.
        robot_near_target: m, the distance from a sensed target within which another sensed
            robot counts as "near to that target". None (default): the sensing range, i.e.
            close enough to observe that target too; `Scenario` stores the resolved value.
        min_weight: floor of the weight (> 0).

    The old reading is rule "per-step", scope "robot", recovery "per-step" and
    robot_near_target 0.40.
    """

    decrease_ratio: float = 0.95
    rule: str = "per-encounter"
    scope: str = "target"
    recovery: str = "on-loss"
    robot_near_target: float | None = None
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
        nearby: m, 'nearby' of Reward_NR, an open choice. The paper: "Reward_NR: near robot
            reward (negative) if other robot(s) is nearby", with "the input state of the
            learning as the number of targets and robots detected". None (default): the
            sensing range, so a robot is nearby when it is detected; `Scenario` stores the
            resolved value. The old reading was 0.40 m (closer than merely sensed).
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
    nearby: float | None = None
    max_count: int = 8
    credit: str = "previous"


@dataclass(frozen=True)
class TargetParams:
    """Target motion: a random-heading walk reflecting off the walls (`museum_mj.sim.targets`).

    An open choice: the paper says only "several targets move in the environment" and "for
    the robots, the number and motion pattern of the targets are unknown".

    Attributes:
        speed: m/s, below the robots' top speed (0.30 m/s).
        heading_noise: heading diffusion, rad/sqrt(s): the heading takes a Gaussian step of
            `heading_noise * sqrt(dt)` each control step.
        radius: m, the visual size; targets keep this far from the walls (< half the arena).
    """

    speed: float = 0.10
    heading_noise: float = 0.6
    radius: float = 0.05
