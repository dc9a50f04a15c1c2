"""The concurrent learner for one episode, as `museum_mj.control.learner.ConcurrentLearner`.

Per robot and step, in the reference's order: the state (other robots sensed, targets
sensed), each clipped at `max_count`; from the second step on the reward terms (Reward_TT,
Reward_NR by glibc's `hypot` of each sensed robot's reading, Reward_SC from the integer
change of state) summed in that order; with credit "previous" the value of (previous state,
action in force) increased by the reward; the steps without change counted; a reselection
when the state changed or the count reached `reselect_steps`: the value of each action in
the new state plus (2 u - 1) * exploration, u the step's pre-drawn uniform in [0, 1), the
first highest winning as `argmax` does; with credit "current" the value of (new state, new
action) increased; the visit counted. Then the `LearningTrace` of state (1, 1): robot-steps
per action over each window, and at each window's end the mean over robots of (1, 1)'s
values (summed in robot order from robot 0, then divided, as NumPy's mean over the robot
axis of the value table does with two or more actions; with a single action and more than
8 robots NumPy sums pairwise and the last bit may differ; the report rounds to 4 digits).

Layouts (E episodes, R robots, A actions, S = max_count + 1 counts): values (E, R, S * S, A),
cell a * S + b for a robots and b targets sensed (the reference's (E, R, S, S, A) reshaped);
visits (E, R, S * S).
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.geometry import within
from museum_mj.sim.params import LearningParams


@wp.struct
class LearnerRule:
    """`params.LearningParams` (resolved) and the trace's window, for the engine."""

    reward_track_target: wp.float64
    reward_near_robot: wp.float64
    reward_state_change_targets: wp.float64
    reward_state_change_robots: wp.float64
    exploration: wp.float64
    nearby: wp.float64  # m
    reselect_steps: wp.int32
    max_count: wp.int32
    credit_current: wp.bool
    window: wp.int32  # control steps of a `LearningTrace` window


def learner_rule(p: LearningParams, window: int) -> LearnerRule:
    """The engine's form of a scenario's resolved `LearningParams`; `window` in steps."""
    k = LearnerRule()
    k.reward_track_target = float(p.reward_track_target)
    k.reward_near_robot = float(p.reward_near_robot)
    k.reward_state_change_targets = float(p.reward_state_change_targets)
    k.reward_state_change_robots = float(p.reward_state_change_robots)
    k.exploration = float(p.exploration)
    k.nearby = float(p.nearby)
    k.reselect_steps = int(p.reselect_steps)
    k.max_count = int(p.max_count)
    k.credit_current = p.credit == "current"
    k.window = int(window)
    return k


@wp.func
def near_robot(
    e: wp.int32,
    r: wp.int32,
    robot_xy: wp.array4d(dtype=wp.float64),
    robot_seen: wp.array3d(dtype=wp.bool),
    nearby: wp.float64,
) -> wp.bool:
    """Robot r senses another robot within `nearby` m (its reading's `hypot` <= nearby)."""
    for j in range(robot_seen.shape[2]):
        if robot_seen[e, r, j] and within(robot_xy[e, r, j, 0], robot_xy[e, r, j, 1], nearby):
            return True
    return False


@wp.func
def select_action(
    e: wp.int32,
    r: wp.int32,
    cell: wp.int32,
    u: wp.array4d(dtype=wp.float64),
    t: wp.int32,
    q: wp.array4d(dtype=wp.float64),
    exploration: wp.float64,
) -> wp.int32:
    """The first action of the highest value in `cell` plus (2 u[e, t, r] - 1) * exploration."""
    best = wp.int32(0)
    top = wp.float64(0.0)
    for i in range(q.shape[3]):
        v = q[e, r, cell, i] + (wp.float64(2.0) * u[e, t, r, i] - wp.float64(1.0)) * exploration
        if i == 0 or v > top:
            best = i
            top = v
    return best


@wp.func
def record_trace(
    e: wp.int32,
    k: LearnerRule,
    q: wp.array4d(dtype=wp.float64),
    action: wp.array2d(dtype=wp.int32),
    state: wp.array3d(dtype=wp.int32),
    steps: wp.array(dtype=wp.int32),
    counts: wp.array2d(dtype=wp.int64),
    window_counts: wp.array3d(dtype=wp.int64),
    window_values: wp.array3d(dtype=wp.float64),
):
    """`LearningTrace.record`: count the robots in state (1, 1) by action, and at a window's
    end store the counts and the mean (1, 1) values as window steps / window - 1 (if the
    (E, K, A) outputs hold it) and restart the counts."""
    n_robots = action.shape[1]
    for r in range(n_robots):
        if state[e, r, 0] == 1 and state[e, r, 1] == 1:
            counts[e, action[e, r]] = counts[e, action[e, r]] + wp.int64(1)
    steps[e] = steps[e] + 1
    if steps[e] % k.window == 0:
        w = steps[e] / k.window - 1
        cell = k.max_count + 2  # (1, 1): 1 * S + 1
        for i in range(counts.shape[1]):
            if w < window_counts.shape[1]:
                total = q[e, 0, cell, i]
                for r in range(1, n_robots):
                    total = total + q[e, r, cell, i]
                window_counts[e, w, i] = counts[e, i]
                window_values[e, w, i] = total / wp.float64(n_robots)
            counts[e, i] = wp.int64(0)


@wp.func
def learner_episode(
    e: wp.int32,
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
    """One step of learning and selection for every robot of episode e (module docstring).

    Args:
        t: the step's index into the pre-drawn uniforms `u` (E, T, R, A) in [0, 1).
        actions: (A,) the weights to choose from.
        q, visits: values (E, R, S * S, A) and visit counts (E, R, S * S), in/out.
        action, state, unchanged: (E, R) action index, (E, R, 2) state (robots, targets),
            (E, R) steps without change, in/out (zeros at the start).
        steps: (E,) steps taken so far, in/out (0 at the start: the step only selects).
        terms: (E, R, 3) out, the reward terms track_target, near_robot, state_change of
            the step just taken (zeros at the first step).
        weights: (E, R) out, the weight of each robot's action.
        counts, window_counts, window_values: the trace (see `record_trace`).
    """
    size = k.max_count + 1
    started = steps[e] > 0
    for r in range(robot_seen.shape[1]):
        n_robots = wp.int32(0)
        for j in range(robot_seen.shape[2]):
            if robot_seen[e, r, j]:
                n_robots += 1
        n_targets = wp.int32(0)
        for m in range(target_seen.shape[2]):
            if target_seen[e, r, m]:
                n_targets += 1
        a = wp.min(n_robots, k.max_count)
        b = wp.min(n_targets, k.max_count)
        was_a = state[e, r, 0]
        was_b = state[e, r, 1]
        reselect = wp.bool(True)
        reward = wp.float64(0.0)
        track = wp.float64(0.0)
        near = wp.float64(0.0)
        change = wp.float64(0.0)
        if started:
            if n_targets > 0:
                track = k.reward_track_target
            if near_robot(e, r, robot_xy, robot_seen, k.nearby):
                near = k.reward_near_robot
            changed = a != was_a or b != was_b
            if changed:
                change = (wp.float64(b - was_b) * k.reward_state_change_targets
                          - wp.float64(a - was_a) * k.reward_state_change_robots)  # fmt: skip
            reward = track + near + change
            if not k.credit_current:
                was = was_a * size + was_b
                q[e, r, was, action[e, r]] = q[e, r, was, action[e, r]] + reward
            calm = unchanged[e, r] + 1
            if changed:
                calm = 0
            reselect = changed or calm >= k.reselect_steps
            if reselect:
                calm = 0
            unchanged[e, r] = calm
        terms[e, r, 0] = track
        terms[e, r, 1] = near
        terms[e, r, 2] = change
        cell = a * size + b
        if reselect:
            action[e, r] = select_action(e, r, cell, u, t, q, k.exploration)
        if started and k.credit_current:
            q[e, r, cell, action[e, r]] = q[e, r, cell, action[e, r]] + reward
        visits[e, r, cell] = visits[e, r, cell] + wp.int64(1)
        state[e, r, 0] = a
        state[e, r, 1] = b
        weights[e, r] = actions[action[e, r]]
    record_trace(e, k, q, action, state, steps, counts, window_counts, window_values)
