"""Thin kernels that run the engine's weight policies once per episode (one thread each).

They exist to test the policies against the NumPy reference (`museum_mj.engine.policy_arrays`
wraps them); the engine's step will call the same functions from its per-episode thread.
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.learner import LearnerRule, learner_episode
from museum_mj.engine.policies import AllAdjustRule, all_adjust_episode, fixed_weights

# No fused multiply-add: NumPy rounds every product and sum (see `museum_mj.engine.kernels`)
wp.set_module_options({"fuse_fp": False, "enable_backward": False})  # no adjoints


@wp.kernel
def fixed_weight_kernel(weight: wp.float64, weights: wp.array2d(dtype=wp.float64)):
    fixed_weights(wp.tid(), weight, weights)


@wp.kernel
def all_adjust_kernel(
    target_xy: wp.array4d(dtype=wp.float64),
    target_seen: wp.array3d(dtype=wp.bool),
    robot_xy: wp.array4d(dtype=wp.float64),
    robot_seen: wp.array3d(dtype=wp.bool),
    k: AllAdjustRule,
    was_crowded: wp.array3d(dtype=wp.bool),
    target_weights: wp.array3d(dtype=wp.float64),
    weights: wp.array2d(dtype=wp.float64),
):
    all_adjust_episode(wp.tid(), target_xy, target_seen, robot_xy, robot_seen, k,
                       was_crowded, target_weights, weights)  # fmt: skip


@wp.kernel
def learner_kernel(
    t: wp.int32,
    target_seen: wp.array3d(dtype=wp.bool),
    robot_xy: wp.array4d(dtype=wp.float64),
    robot_seen: wp.array3d(dtype=wp.bool),
    k: LearnerRule,
    actions: wp.array(dtype=wp.float64),
    u: wp.array4d(dtype=wp.float64),
    q: wp.array4d(dtype=wp.float64),
    visits: wp.array3d(dtype=wp.int64),
    action: wp.array2d(dtype=wp.int32),
    state: wp.array3d(dtype=wp.int32),
    unchanged: wp.array2d(dtype=wp.int32),
    steps: wp.array(dtype=wp.int32),
    terms: wp.array3d(dtype=wp.float64),
    weights: wp.array2d(dtype=wp.float64),
    counts: wp.array2d(dtype=wp.int64),
    window_counts: wp.array3d(dtype=wp.int64),
    window_values: wp.array3d(dtype=wp.float64),
):
    learner_episode(wp.tid(), t, target_seen, robot_xy, robot_seen, k, actions, u, q, visits,
                    action, state, unchanged, steps, terms, weights, counts, window_counts,
                    window_values)  # fmt: skip
