"""The kinematic twin's control steps for whole episodes: one Warp kernel, one thread each.

`step_kernel` runs a block of control steps of every robot and target of its episode with
one of the built-in weight policies (`MODE_APF`, `MODE_ALL_ADJUST`, `MODE_LEARNING`), in the
order of `museum_mj.episode.run_episodes` with the kinematic backend:

1. the policy's update from the current readings (fixed weight 1.0, all-adjust, or the
   learner, whose reward terms are those of the readings after the step before);
2. per robot the APF vector with those weights (all-adjust with scope "target": its weights
   per target) plus the wander vector, driven to wheel speeds; wander dead-reckons the
   rotation of those wheels (`museum_mj.control.Controller.act`);
3. the backend's saturation of the wheels, the targets' step, the twin's step
   (`museum_mj.sim.backends.base.BatchBackend.step`), then the readings and the metric sums.

The block's first step at t0 == 0 first places the targets and senses the start, as the
backend's reset and the loop's first `sense` do. All state lives in the (E, ...) arrays the
caller allocates (`museum_mj.engine.twin_episodes`); random numbers come pre-drawn per block
of steps, index k within the block.
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.apf import APFKnots, apf_robot
from museum_mj.engine.drive import DriveLaw, drive_robot
from museum_mj.engine.learner import LearnerRule, learner_episode
from museum_mj.engine.metrics import record_metrics
from museum_mj.engine.policies import AllAdjustRule, all_adjust_episode, fixed_weights
from museum_mj.engine.sensing import sense_robot
from museum_mj.engine.twin import saturate, twin_step
from museum_mj.engine.world import (
    TargetWalk,
    targets_reset,
    targets_step,
    wander_turned,
    wander_vector,
)

# No fused multiply-add, as in every module holding engine kernels (see engine.kernels)
wp.set_module_options({"fuse_fp": False})

MODE_APF = wp.constant(0)
MODE_ALL_ADJUST = wp.constant(1)
MODE_LEARNING = wp.constant(2)


@wp.struct
class TwinConstants:
    """What a block of steps reads but never changes: the scenario's laws and constants."""

    knots: APFKnots
    law: DriveLaw
    walk: TargetWalk
    adjust: AllAdjustRule
    learn: LearnerRule
    turn_probability: wp.float64
    strength: wp.float64  # the wander vector's scale
    dt: wp.float64  # s, the control step
    sensing_range: wp.float64  # m


@wp.func
def sense_episode(
    e: wp.int32,
    c: TwinConstants,
    walls: wp.array2d(dtype=wp.float64),
    poses: wp.array3d(dtype=wp.float64),
    targets: wp.array3d(dtype=wp.float64),
    target_xy: wp.array4d(dtype=wp.float64),
    target_seen: wp.array3d(dtype=wp.bool),
    robot_xy: wp.array4d(dtype=wp.float64),
    robot_seen: wp.array3d(dtype=wp.bool),
    wall_xy: wp.array4d(dtype=wp.float64),
    wall_seen: wp.array3d(dtype=wp.bool),
):
    """The readings of every robot of episode e (see `engine.sensing.sense_robot`)."""
    for r in range(poses.shape[1]):
        sense_robot(e, r, poses, targets, walls, c.sensing_range, target_xy, target_seen,
                    robot_xy, robot_seen, wall_xy, wall_seen)  # fmt: skip


@wp.kernel
def step_kernel(
    mode: wp.int32,
    t0: wp.int32,
    n_steps: wp.int32,
    c: TwinConstants,
    wheel_radius: wp.array(dtype=wp.float64),
    axle_length: wp.array(dtype=wp.float64),
    chassis_radius: wp.array(dtype=wp.float64),
    max_wheel_speed: wp.array(dtype=wp.float64),
    walls: wp.array2d(dtype=wp.float64),
    actions: wp.array(dtype=wp.float64),
    target_start: wp.array3d(dtype=wp.float64),
    target_noise: wp.array3d(dtype=wp.float64),
    wander_u: wp.array4d(dtype=wp.float64),
    learner_u: wp.array4d(dtype=wp.float64),
    poses: wp.array3d(dtype=wp.float64),
    target_pos: wp.array3d(dtype=wp.float64),
    target_heading: wp.array2d(dtype=wp.float64),
    target_xy: wp.array4d(dtype=wp.float64),
    target_seen: wp.array3d(dtype=wp.bool),
    robot_xy: wp.array4d(dtype=wp.float64),
    robot_seen: wp.array3d(dtype=wp.bool),
    wall_xy: wp.array4d(dtype=wp.float64),
    wall_seen: wp.array3d(dtype=wp.bool),
    wheels: wp.array3d(dtype=wp.float64),
    push: wp.array3d(dtype=wp.float64),
    wander_heading: wp.array2d(dtype=wp.float64),
    wander_vec: wp.array3d(dtype=wp.float64),
    weights: wp.array2d(dtype=wp.float64),
    attraction: wp.array3d(dtype=wp.float64),
    was_crowded: wp.array3d(dtype=wp.bool),
    target_weights: wp.array3d(dtype=wp.float64),
    q: wp.array4d(dtype=wp.float64),
    visits: wp.array3d(dtype=wp.int64),
    action: wp.array2d(dtype=wp.int32),
    state: wp.array3d(dtype=wp.int32),
    unchanged: wp.array2d(dtype=wp.int32),
    steps: wp.array(dtype=wp.int32),
    terms: wp.array3d(dtype=wp.float64),
    counts: wp.array2d(dtype=wp.int64),
    window_counts: wp.array3d(dtype=wp.int64),
    window_values: wp.array3d(dtype=wp.float64),
    observers: wp.array2d(dtype=wp.int32),
    waste_steps: wp.array(dtype=wp.int64),
    targets_observed_sum: wp.array(dtype=wp.float64),
    free_robots_sum: wp.array(dtype=wp.float64),
    unneeded_robots_sum: wp.array(dtype=wp.float64),
):
    """Steps t0 .. t0 + n_steps - 1 of episode e = tid (module docstring).

    Shapes (E episodes, R robots, M targets, W walls, A actions, B >= n_steps): per robot
    (R,) m and rad/s; walls (W, 4) m; target_start (E, M, 3) and the block's draws:
    target_noise (E, B, M) normal, wander_u (E, B, R, 2) and learner_u (E, B, R, A) uniform.
    State: poses (E, R, 3), targets (E, M, 2) and (E, M), the readings as
    `engine.sensing.sense_robot` writes them, wheels and push (E, R, 2), wander (E, R) and
    (E, R, 2), weights (E, R), attraction (E, R, M) the weights handed to the APF, the
    policies' state as `engine.policies` and `engine.learner` keep it, observers (E, M)
    scratch and the metric sums (E,).
    """
    e = wp.tid()
    n_robots = poses.shape[1]
    n_targets = target_pos.shape[1]
    if t0 == 0:
        targets_reset(e, target_start, c.walk.bound, target_pos, target_heading)
        sense_episode(e, c, walls, poses, target_pos, target_xy, target_seen, robot_xy,
                      robot_seen, wall_xy, wall_seen)  # fmt: skip
    per_target = mode == MODE_ALL_ADJUST and c.adjust.per_target
    for k in range(n_steps):
        if mode == MODE_APF:
            fixed_weights(e, wp.float64(1.0), weights)
        elif mode == MODE_ALL_ADJUST:
            all_adjust_episode(e, target_xy, target_seen, robot_xy, robot_seen, c.adjust,
                               was_crowded, target_weights, weights)  # fmt: skip
        else:
            learner_episode(e, k, target_seen, robot_xy, robot_seen, c.learn, actions,
                            learner_u, q, visits, action, state, unchanged, steps, terms,
                            weights, counts, window_counts, window_values)  # fmt: skip
        for r in range(n_robots):
            for m in range(n_targets):
                if per_target:
                    attraction[e, r, m] = target_weights[e, r, m]
                else:
                    attraction[e, r, m] = weights[e, r]
        wander_vector(e, k, wander_u, target_seen, c.turn_probability, c.strength,
                      wander_heading, wander_vec)  # fmt: skip
        for r in range(n_robots):
            pull, robots, walled = apf_robot(e, r, target_xy, target_seen, robot_xy,
                                             robot_seen, wall_xy, wall_seen, attraction,
                                             c.knots)  # fmt: skip
            fx = pull[0] + robots[0] + walled[0] + wander_vec[e, r, 0]
            fy = pull[1] + robots[1] + walled[1] + wander_vec[e, r, 1]
            left, right = drive_robot(fx, fy, c.law, wheel_radius[r], axle_length[r],
                                      max_wheel_speed[r])  # fmt: skip
            wheels[e, r, 0] = left
            wheels[e, r, 1] = right
        wander_turned(e, wheels, wheel_radius, axle_length, c.dt, wander_heading)
        saturate(e, wheels, max_wheel_speed)
        targets_step(e, k, target_noise, c.walk, target_pos, target_heading)
        twin_step(e, wheels, wheel_radius, axle_length, chassis_radius, walls, c.dt, poses, push)
        sense_episode(e, c, walls, poses, target_pos, target_xy, target_seen, robot_xy,
                      robot_seen, wall_xy, wall_seen)  # fmt: skip
        record_metrics(e, target_seen, observers, waste_steps, targets_observed_sum,
                       free_robots_sum, unneeded_robots_sum)  # fmt: skip
