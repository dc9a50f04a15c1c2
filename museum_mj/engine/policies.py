"""The APF and all-adjust weight policies for one episode, as `museum_mj.control` runs them.

- `fixed_weights`: pure APF (`control.weighting.FixedWeight`), every robot's weight 1.0;
- `all_adjust_episode`: `control.all_adjust.AllAdjust.update` for all robots of one episode,
  every rule, scope and recovery: a robot is crowded on a target it senses when another
  robot it senses lies within `robot_near_target` m of it (glibc's `hypot` of the gap robot -
  target, as the reference); an encounter begins where crowded follows not crowded; the
  weight is lowered to max(w * ratio, min_weight), recovered to min(w / ratio, 1.0) or reset
  to 1.0 on loss, in the reference's order of choices. With scope "target" a robot's single
  weight is its weight on the nearest sensed target (first in slot order on a tie, as
  `argmin`), 1.0 when it senses none.

Readings are the sensing building block's arrays (`museum_mj.engine.sensing.sense_robot`):
target_xy (E, R, M, 2) m and target_seen (E, R, M), robot_xy (E, R, R, 2) m and robot_seen
(E, R, R), in each robot's frame.
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.geometry import hypot, within
from museum_mj.sim.params import AllAdjustParams

RULE_PER_ENCOUNTER, RULE_PER_STEP = 0, 1
RECOVERY_ON_LOSS, RECOVERY_PER_STEP = 0, 1
_RULES = {"per-encounter": RULE_PER_ENCOUNTER, "per-step": RULE_PER_STEP}
_RECOVERIES = {"on-loss": RECOVERY_ON_LOSS, "per-step": RECOVERY_PER_STEP}


@wp.struct
class AllAdjustRule:
    """`params.AllAdjustParams` with its choices as integers (see `all_adjust_rule`)."""

    decrease_ratio: wp.float64
    min_weight: wp.float64
    robot_near_target: wp.float64  # m
    rule: wp.int32
    per_target: wp.bool
    recovery: wp.int32


def all_adjust_rule(p: AllAdjustParams) -> AllAdjustRule:
    """The engine's form of a scenario's resolved `AllAdjustParams` (no None left)."""
    k = AllAdjustRule()
    k.decrease_ratio = float(p.decrease_ratio)
    k.min_weight = float(p.min_weight)
    k.robot_near_target = float(p.robot_near_target)
    k.rule = _RULES[p.rule]
    k.per_target = p.scope == "target"
    k.recovery = _RECOVERIES[p.recovery]
    return k


@wp.func
def fixed_weights(e: wp.int32, weight: wp.float64, weights: wp.array2d(dtype=wp.float64)):
    """Pure APF: every robot of episode e puts `weight` (1.0 for the paper) on its targets."""
    for r in range(weights.shape[1]):
        weights[e, r] = weight


@wp.func
def crowded_on(
    e: wp.int32,
    r: wp.int32,
    m: wp.int32,
    target_xy: wp.array4d(dtype=wp.float64),
    target_seen: wp.array3d(dtype=wp.bool),
    robot_xy: wp.array4d(dtype=wp.float64),
    robot_seen: wp.array3d(dtype=wp.bool),
    distance: wp.float64,
) -> wp.bool:
    """Robot r senses target m and another robot it senses within `distance` m of it (the
    `hypot` of the gap between their readings <= distance)."""
    if not target_seen[e, r, m]:
        return False
    for j in range(robot_seen.shape[2]):
        gap_x = robot_xy[e, r, j, 0] - target_xy[e, r, m, 0]
        gap_y = robot_xy[e, r, j, 1] - target_xy[e, r, m, 1]
        if robot_seen[e, r, j] and within(gap_x, gap_y, distance):
            return True
    return False


@wp.func
def adjusted(
    w: wp.float64, decrease: wp.bool, crowded: wp.bool, lost: wp.bool, k: AllAdjustRule
) -> wp.float64:
    """One weight after a step: lowered, recovered, reset or held, as the reference chooses."""
    if decrease:
        return wp.max(w * k.decrease_ratio, k.min_weight)
    if k.recovery == RECOVERY_PER_STEP:
        if k.rule == RULE_PER_ENCOUNTER and crowded:  # later steps of an encounter hold
            return w
        return wp.min(w / k.decrease_ratio, wp.float64(1.0))
    if lost:
        return wp.float64(1.0)
    return w


@wp.func
def nearest_target_weight(
    e: wp.int32,
    r: wp.int32,
    target_xy: wp.array4d(dtype=wp.float64),
    target_seen: wp.array3d(dtype=wp.bool),
    target_weights: wp.array3d(dtype=wp.float64),
) -> wp.float64:
    """Robot r's weight on its nearest sensed target (the first of equals), 1.0 if none."""
    best = wp.int32(-1)
    nearest = wp.float64(0.0)
    for m in range(target_seen.shape[2]):
        if target_seen[e, r, m]:
            d = hypot(target_xy[e, r, m, 0], target_xy[e, r, m, 1])
            if best < 0 or d < nearest:
                best = m
                nearest = d
    if best < 0:
        return wp.float64(1.0)
    return target_weights[e, r, best]


@wp.func
def all_adjust_episode(
    e: wp.int32,
    target_xy: wp.array4d(dtype=wp.float64),
    target_seen: wp.array3d(dtype=wp.bool),
    robot_xy: wp.array4d(dtype=wp.float64),
    robot_seen: wp.array3d(dtype=wp.bool),
    k: AllAdjustRule,
    was_crowded: wp.array3d(dtype=wp.bool),
    target_weights: wp.array3d(dtype=wp.float64),
    weights: wp.array2d(dtype=wp.float64),
):
    """One step of all-adjust for every robot of episode e.

    Args:
        was_crowded: (E, R, M) in/out, whether each robot was crowded on each target in the
            step before (False at the start).
        target_weights: (E, R, M) in/out, the per-target weights with scope "target" (1.0 at
            the start); unused with scope "robot".
        weights: (E, R) in/out, the weight in force with scope "robot"; with scope "target"
            written as the weight on the nearest sensed target.
    """
    n_targets = target_seen.shape[2]
    for r in range(target_seen.shape[1]):
        any_began = wp.bool(False)
        any_crowded = wp.bool(False)
        any_seen = wp.bool(False)
        for m in range(n_targets):
            crowded = crowded_on(e, r, m, target_xy, target_seen, robot_xy, robot_seen,
                                 k.robot_near_target)  # fmt: skip
            began = crowded and not was_crowded[e, r, m]
            was_crowded[e, r, m] = crowded
            seen = target_seen[e, r, m]
            any_began = any_began or began
            any_crowded = any_crowded or crowded
            any_seen = any_seen or seen
            if k.per_target:
                decrease = crowded if k.rule == RULE_PER_STEP else began
                target_weights[e, r, m] = adjusted(
                    target_weights[e, r, m], decrease, crowded, not seen, k
                )
        if k.per_target:
            weights[e, r] = nearest_target_weight(e, r, target_xy, target_seen, target_weights)
        else:
            decrease = any_crowded if k.rule == RULE_PER_STEP else any_began
            weights[e, r] = adjusted(weights[e, r], decrease, any_crowded, not any_seen, k)
