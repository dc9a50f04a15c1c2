"""Thin kernels running the engine's world functions, one thread per episode, over a block
of control steps, recording the state after every step (for the equivalence tests, through
`museum_mj.engine.world_arrays`)."""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.metrics import record_metrics
from museum_mj.engine.twin import saturate, twin_step
from museum_mj.engine.world import (
    TargetWalk,
    targets_reset,
    targets_step,
    wander_turned,
    wander_vector,
)

# No fused multiply-add, as in every module holding engine kernels (see engine.kernels)
wp.set_module_options({"fuse_fp": False, "enable_backward": False})  # no adjoints


@wp.kernel
def targets_kernel(
    start: wp.array3d(dtype=wp.float64),
    noise: wp.array3d(dtype=wp.float64),
    walk: TargetWalk,
    position: wp.array3d(dtype=wp.float64),
    heading: wp.array2d(dtype=wp.float64),
    position_log: wp.array4d(dtype=wp.float64),
    heading_log: wp.array3d(dtype=wp.float64),
):
    """Reset from `start` (E, M, 3), then one step per noise[e, k] (E, steps, M); logs
    (E, steps, M, 2) and (E, steps, M)."""
    e = wp.tid()
    targets_reset(e, start, walk, position, heading)
    for k in range(noise.shape[1]):
        targets_step(e, k, noise, walk, position, heading)
        for m in range(position.shape[1]):
            position_log[e, k, m, 0] = position[e, m, 0]
            position_log[e, k, m, 1] = position[e, m, 1]
            heading_log[e, k, m] = heading[e, m]


@wp.kernel
def wander_kernel(
    uniforms: wp.array4d(dtype=wp.float64),
    seen_log: wp.array4d(dtype=wp.bool),
    wheels_log: wp.array4d(dtype=wp.float64),
    turn_probability: wp.float64,
    strength: wp.float64,
    wheel_radius: wp.array(dtype=wp.float64),
    axle_length: wp.array(dtype=wp.float64),
    dt: wp.float64,
    target_seen: wp.array3d(dtype=wp.bool),
    wheels: wp.array3d(dtype=wp.float64),
    heading: wp.array2d(dtype=wp.float64),
    vector: wp.array3d(dtype=wp.float64),
    vector_log: wp.array4d(dtype=wp.float64),
    heading_log: wp.array4d(dtype=wp.float64),
):
    """Per step k: the wander vector for seen_log[e, k] (E, steps, R, M), then the turn of
    wheels_log[e, k] (E, steps, R, 2); logs the vectors (E, steps, R, 2) and the headings
    after each (E, steps, R, 2)."""
    e = wp.tid()
    n_robots = heading.shape[1]
    for k in range(uniforms.shape[1]):
        for r in range(n_robots):
            for m in range(target_seen.shape[2]):
                target_seen[e, r, m] = seen_log[e, k, r, m]
            wheels[e, r, 0] = wheels_log[e, k, r, 0]
            wheels[e, r, 1] = wheels_log[e, k, r, 1]
        wander_vector(e, k, uniforms, target_seen, turn_probability, strength, heading, vector)
        for r in range(n_robots):
            heading_log[e, k, r, 0] = heading[e, r]
        wander_turned(e, wheels, wheel_radius, axle_length, dt, heading)
        for r in range(n_robots):
            heading_log[e, k, r, 1] = heading[e, r]
            vector_log[e, k, r, 0] = vector[e, r, 0]
            vector_log[e, k, r, 1] = vector[e, r, 1]


@wp.kernel
def twin_kernel(
    wheels_log: wp.array4d(dtype=wp.float64),
    wheel_radius: wp.array(dtype=wp.float64),
    axle_length: wp.array(dtype=wp.float64),
    chassis_radius: wp.array(dtype=wp.float64),
    max_wheel_speed: wp.array(dtype=wp.float64),
    walls: wp.array2d(dtype=wp.float64),
    obstacles: wp.array2d(dtype=wp.float64),
    dt: wp.float64,
    wheels: wp.array3d(dtype=wp.float64),
    poses: wp.array3d(dtype=wp.float64),
    push: wp.array3d(dtype=wp.float64),
    poses_log: wp.array4d(dtype=wp.float64),
):
    """One twin step per wheels_log[e, k] (E, steps, R, 2), saturated first, from `poses`
    (E, R, 3); logs the poses after each (E, steps, R, 3)."""
    e = wp.tid()
    n_robots = poses.shape[1]
    for k in range(wheels_log.shape[1]):
        for r in range(n_robots):
            wheels[e, r, 0] = wheels_log[e, k, r, 0]
            wheels[e, r, 1] = wheels_log[e, k, r, 1]
        saturate(e, wheels, max_wheel_speed)
        twin_step(e, wheels, wheel_radius, axle_length, chassis_radius, walls, obstacles, dt, poses,
                  push)  # fmt: skip
        for r in range(n_robots):
            for c in range(3):
                poses_log[e, k, r, c] = poses[e, r, c]


@wp.kernel
def metrics_kernel(
    seen_log: wp.array4d(dtype=wp.bool),
    target_seen: wp.array3d(dtype=wp.bool),
    observers: wp.array2d(dtype=wp.int32),
    waste_steps: wp.array(dtype=wp.int64),
    targets_observed_sum: wp.array(dtype=wp.float64),
    free_robots_sum: wp.array(dtype=wp.float64),
    unneeded_robots_sum: wp.array(dtype=wp.float64),
    waste_log: wp.array2d(dtype=wp.int64),
    sums_log: wp.array3d(dtype=wp.float64),
):
    """Record seen_log[e, k] (E, steps, R, M) per step; logs the running sums after each:
    waste steps (E, steps) and targets observed, free and unneeded robots (E, steps, 3)."""
    e = wp.tid()
    for k in range(seen_log.shape[1]):
        for r in range(target_seen.shape[1]):
            for m in range(target_seen.shape[2]):
                target_seen[e, r, m] = seen_log[e, k, r, m]
        record_metrics(e, target_seen, observers, waste_steps, targets_observed_sum,
                       free_robots_sum, unneeded_robots_sum)  # fmt: skip
        waste_log[e, k] = waste_steps[e]
        sums_log[e, k, 0] = targets_observed_sum[e]
        sums_log[e, k, 1] = free_robots_sum[e]
        sums_log[e, k, 2] = unneeded_robots_sum[e]
