"""The all-adjust heuristic under each reading of the paper's rule.

The old reading (`OLD`: rule "per-step", scope "robot", recovery "per-step", near 0.40 m):
x0.95 per crowded step down to 0.05, /0.95 per other step up to 1. A step is crowded for a
robot when it senses a target and another sensed robot lies within 0.40 m of that target
(`robot_near_sensed_target`), measured in the robot's own frame.

The default reading (rule "per-encounter", scope "target", recovery "on-loss", near = the
sensing range 0.5 m): x0.95 once per encounter on the weight of that target, which returns to
1.0 when the target is out of range.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from handmade import hand_readings, stack_episodes

from museum_mj import Scenario
from museum_mj.control import Controller
from museum_mj.control.all_adjust import (
    AllAdjust,
    crowded_on_targets,
    nearest_target_weight,
    robot_near_sensed_target,
)
from museum_mj.control.apf import apf_forces
from museum_mj.sim.scenario import AllAdjustParams, ConfigError
from museum_mj.sim.seeding import episode_streams
from museum_mj.sim.sensing import sense

OLD = AllAdjustParams(rule="per-step", scope="robot", recovery="per-step", robot_near_target=0.40)

# Robot 0 sees the target 0.3 m ahead and robot 1 at (0.3, 0.3): 0.3 m from the target.
CROWDED = hand_readings(targets={(0, 0, 0): (0.3, 0.0)}, robots={(0, 0, 1): (0.3, 0.3)})
# Robot 1 at (-0.15, 0): sensed (0.15 m away) but 0.45 m from the target: not crowded.
APART = hand_readings(targets={(0, 0, 0): (0.3, 0.0)}, robots={(0, 0, 1): (-0.15, 0.0)})
# Robot 1 0.1 m from robot 0, no target sensed: not crowded.
NO_TARGET = hand_readings(robots={(0, 0, 1): (0.1, 0.0)})
ALONE = hand_readings(targets={(0, 0, 0): (0.3, 0.0)})
NOTHING = hand_readings()


@pytest.fixture
def p() -> AllAdjustParams:
    """The old reading, for the tests of that rule."""
    assert (OLD.decrease_ratio, OLD.robot_near_target, OLD.min_weight) == (0.95, 0.40, 0.05)
    return OLD


def test_defaults_are_the_chosen_reading():
    p = AllAdjustParams()
    assert (p.decrease_ratio, p.rule, p.scope, p.recovery) == (
        0.95,
        "per-encounter",
        "target",
        "on-loss",
    )
    assert (p.robot_near_target, p.min_weight) == (None, 0.05)
    sc = Scenario.preset("1t2r")
    assert sc.all_adjust.robot_near_target == sc.sensing_range == 0.5


def test_robot_near_sensed_target_cases(p):
    d = p.robot_near_target
    np.testing.assert_array_equal(robot_near_sensed_target(CROWDED, d), [[True, False]])
    for readings in (APART, NO_TARGET, ALONE, NOTHING):
        np.testing.assert_array_equal(robot_near_sensed_target(readings, d), [[False, False]])


def test_unseen_robot_near_target_does_not_count(p):
    # Robot 1's position is at the target but flagged unseen (as beyond range).
    r = hand_readings(targets={(0, 0, 0): (0.3, 0.0)})
    r.robot_xy[0, 0, 1] = (0.3, 0.0)
    assert not robot_near_sensed_target(r, p.robot_near_target).any()
    # The zeroed slot of an unseen robot sits at the origin: a target within 0.40 m of the
    # robot itself must not make it crowded.
    r = hand_readings(targets={(0, 0, 0): (0.2, 0.0)})
    assert not robot_near_sensed_target(r, p.robot_near_target).any()


def test_near_check_uses_any_sensed_pair():
    # 3 targets / 3 robots: robot 0 sees targets 0 (0.3, 0) and 1 (0, 0.3); robot 2 at
    # (-0.1, 0.3) is 0.1 m from target 1 (and 0.5 m from target 0): crowded through target 1.
    r = hand_readings(
        n_robots=3,
        n_targets=3,
        targets={(0, 0, 0): (0.3, 0.0), (0, 0, 1): (0.0, 0.3)},
        robots={(0, 0, 2): (-0.1, 0.3)},
    )
    np.testing.assert_array_equal(robot_near_sensed_target(r, 0.40), [[True, False, False]])
    np.testing.assert_array_equal(robot_near_sensed_target(r, 0.05), [[False, False, False]])


def test_from_sense_is_mutual_for_two_robots_on_one_target():
    sc = Scenario.preset("1t2r")
    # robots at (0, 0) and (0.4, 0), target at (0.2, 0.1): 0.224 m from each
    poses = np.array([[[0.0, 0.0, 0.0], [0.4, 0.0, np.pi]]])
    r = sense(poses, np.array([[[0.2, 0.1]]]), sc)
    np.testing.assert_array_equal(robot_near_sensed_target(r, 0.40), [[True, True]])


def test_weight_decreases_by_095_per_crowded_step(p):
    policy = AllAdjust(Scenario.custom(2, 1, all_adjust=p), 1)
    np.testing.assert_array_equal(policy.weights, 1.0)
    for k in range(1, 40):
        w = policy.update(CROWDED)
        assert w[0, 0] == pytest.approx(0.95**k, rel=1e-12)
        assert w[0, 1] == 1.0  # robot 1 sees nothing: stays at 1.0


def test_weight_floors_at_min_weight(p):
    policy = AllAdjust(Scenario.custom(2, 1, all_adjust=p), 1)
    # 0.95**58 = 0.0510 > 0.05 > 0.95**59 = 0.0485: the floor is reached at step 59
    k_floor = math.ceil(math.log(0.05) / math.log(0.95))
    assert k_floor == 59
    for k in range(1, 100):
        w = policy.update(CROWDED)[0, 0]
        if k < k_floor:
            assert w == pytest.approx(0.95**k, rel=1e-12)
        else:
            assert w == 0.05


def test_weight_recovers_up_to_one(p):
    policy = AllAdjust(Scenario.custom(2, 1, all_adjust=p), 1)
    for _ in range(10):
        policy.update(CROWDED)
    assert policy.weights[0, 0] == pytest.approx(0.95**10, rel=1e-12)
    # any other step divides by 0.95: after j of them 0.95**(10 - j)
    for j, readings in zip(range(1, 10), [APART, NO_TARGET, ALONE, NOTHING] * 3, strict=False):
        policy.update(readings)
        assert policy.weights[0, 0] == pytest.approx(0.95 ** (10 - j), rel=1e-12)
    for _ in range(5):  # capped at exactly 1.0
        policy.update(NOTHING)
        assert policy.weights[0, 0] == 1.0


def test_recovery_from_the_floor(p):
    policy = AllAdjust(Scenario.custom(2, 1, all_adjust=p), 1)
    for _ in range(80):
        policy.update(CROWDED)
    assert policy.weights[0, 0] == 0.05
    for j in range(1, 6):
        policy.update(NOTHING)
        assert policy.weights[0, 0] == pytest.approx(0.05 / 0.95**j, rel=1e-12)


def test_alternating_steps(p):
    policy = AllAdjust(Scenario.custom(2, 1, all_adjust=p), 1)
    # down, down, up, down: 0.95, 0.9025, 0.95, 0.9025
    expected = [0.95, 0.95**2, 0.95, 0.95**2]
    for readings, w in zip([CROWDED, CROWDED, APART, CROWDED], expected, strict=True):
        assert policy.update(readings)[0, 0] == pytest.approx(w, rel=1e-12)


def test_other_ratio_and_floor():
    policy = AllAdjust(
        Scenario.custom(2, 1, all_adjust=replace(OLD, decrease_ratio=0.5, min_weight=0.2)), 1
    )
    # 1 -> 0.5 -> 0.25 -> max(0.125, 0.2) = 0.2 -> 0.2; then 0.2/0.5 = 0.4 -> 0.8 -> 1.0
    got = [policy.update(CROWDED)[0, 0] for _ in range(4)]
    got += [policy.update(NOTHING)[0, 0] for _ in range(3)]
    np.testing.assert_allclose(got, [0.5, 0.25, 0.2, 0.2, 0.4, 0.8, 1.0], rtol=1e-12)


def test_episodes_and_robots_are_independent(p):
    both = stack_episodes(CROWDED, NOTHING)
    policy = AllAdjust(Scenario.custom(2, 1, all_adjust=p), 2)
    for _ in range(3):
        w = policy.update(both)
    np.testing.assert_allclose(w, [[0.95**3, 1.0], [1.0, 1.0]], rtol=1e-12)


def test_old_reading_has_no_target_weights(p):
    policy = AllAdjust(Scenario.custom(2, 1, all_adjust=p), 1)
    assert policy.target_weights is None
    policy.update(CROWDED)
    assert policy.target_weights is None and policy.weights.shape == (1, 2)


# --- the default reading: per encounter, per target, reset on loss, near = sensing range ---

# Robot 1 at (-0.3, 0): sensed (0.3 m away) but 0.6 m from the target, beyond the 0.5 m range.
APART_WIDE = hand_readings(targets={(0, 0, 0): (0.3, 0.0)}, robots={(0, 0, 1): (-0.3, 0.0)})


def default_policy(n_robots: int = 2, n_targets: int = 1, **changes) -> AllAdjust:
    sc = Scenario.custom(n_robots, n_targets, all_adjust=AllAdjustParams(**changes))
    return AllAdjust(sc, 1)


def test_near_means_within_the_sensing_range_by_default():
    # APART: robot 1 is 0.45 m from the target: near under the default 0.5 m, not under 0.40 m
    np.testing.assert_array_equal(robot_near_sensed_target(APART, 0.5), [[True, False]])
    np.testing.assert_array_equal(robot_near_sensed_target(APART, 0.40), [[False, False]])
    np.testing.assert_array_equal(robot_near_sensed_target(APART_WIDE, 0.5), [[False, False]])
    policy = default_policy()
    policy.update(APART)
    assert policy.weights[0, 0] == pytest.approx(0.95)
    old_near = default_policy(robot_near_target=0.40)
    old_near.update(APART)
    assert old_near.weights[0, 0] == 1.0


def test_per_encounter_decreases_once_per_encounter():
    policy = default_policy()
    got = []
    script = [CROWDED] * 5 + [APART_WIDE] * 2 + [CROWDED] * 3 + [APART_WIDE] + [CROWDED]
    for readings in script:
        got.append(policy.update(readings)[0, 0])
    # three encounters (runs of crowded steps): one decrease each; between them the target
    # stays in range, so on-loss recovery keeps the weight
    expected = [0.95] * 7 + [0.95**2] * 4 + [0.95**3]
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    np.testing.assert_allclose(policy.target_weights[0, 0], [0.95**3], rtol=1e-12)
    np.testing.assert_array_equal(policy.weights[0, 1], 1.0)  # robot 1 sees nothing


def test_per_step_rule_decreases_every_crowded_step():
    policy = default_policy(rule="per-step")
    got = [policy.update(r)[0, 0] for r in [CROWDED] * 5 + [APART_WIDE]]
    np.testing.assert_allclose(got, [0.95, 0.95**2, 0.95**3, 0.95**4, 0.95**5, 0.95**5])


def test_on_loss_recovery_resets_when_the_target_leaves_the_range():
    policy = default_policy(rule="per-step")
    for _ in range(10):
        policy.update(CROWDED)
    assert policy.target_weights[0, 0, 0] == pytest.approx(0.95**10)
    policy.update(APART_WIDE)  # still in range, not crowded: held
    assert policy.target_weights[0, 0, 0] == pytest.approx(0.95**10)
    policy.update(NO_TARGET)  # out of range: back to 1.0 at once
    assert policy.target_weights[0, 0, 0] == 1.0 and policy.weights[0, 0] == 1.0
    policy.update(CROWDED)  # a new encounter starts from 1.0
    assert policy.weights[0, 0] == pytest.approx(0.95)


def test_per_step_recovery_with_per_encounter_holds_during_the_encounter():
    policy = default_policy(recovery="per-step")
    got = [policy.update(r)[0, 0] for r in [CROWDED] * 3 + [APART_WIDE] * 2]
    # down once, held while still crowded, then /0.95 per step up to 1.0
    np.testing.assert_allclose(got, [0.95, 0.95, 0.95, 1.0, 1.0], rtol=1e-12)
    policy = default_policy(recovery="per-step", rule="per-step")
    for _ in range(3):
        policy.update(CROWDED)
    got = []
    for _ in range(4):
        # out of range, the weight on the target climbs back step by step; the reported
        # (E, R) weight is 1.0 since the robot senses no target
        assert policy.update(NOTHING)[0, 0] == 1.0
        got.append(policy.target_weights[0, 0, 0])
    np.testing.assert_allclose(got, [0.95**2, 0.95, 1.0, 1.0], rtol=1e-12)


def test_per_encounter_floors_at_min_weight():
    policy = default_policy(min_weight=0.8)
    got = [policy.update(r)[0, 0] for r in [CROWDED, APART_WIDE] * 6]
    # 0.95, 0.9025, 0.857, 0.8145, then the floor 0.8
    assert got[-1] == 0.8
    np.testing.assert_allclose(got[::2][:4], [0.95, 0.95**2, 0.95**3, 0.95**4], rtol=1e-12)


# 3 robots, 3 targets: robot 0 senses target 0 at (0.25, 0) and target 1 at (0, 0.3); robot 2
# at (-0.2, 0.4) is 0.224 m from target 1 and 0.60 m from target 0 (beyond the 0.5 m range).
TWO_TARGETS = hand_readings(
    n_robots=3,
    n_targets=3,
    targets={(0, 0, 0): (0.25, 0.0), (0, 0, 1): (0.0, 0.3)},
    robots={(0, 0, 2): (-0.2, 0.4)},
)


def test_per_target_scope_leaves_the_other_target_at_one():
    np.testing.assert_array_equal(crowded_on_targets(TWO_TARGETS, 0.5)[0, 0], [False, True, False])
    policy = default_policy(3, 3)
    policy.update(TWO_TARGETS)
    np.testing.assert_allclose(policy.target_weights[0, 0], [1.0, 0.95, 1.0], rtol=1e-12)
    # reported weight: the one on its nearest sensed target (target 0, 0.25 m): 1.0
    assert policy.weights[0, 0] == 1.0
    np.testing.assert_array_equal(policy.weights[0, 1:], 1.0)
    # scope robot: one weight for both targets
    robot_scope = default_policy(3, 3, scope="robot")
    robot_scope.update(TWO_TARGETS)
    assert robot_scope.target_weights is None
    assert robot_scope.weights[0, 0] == pytest.approx(0.95)


def test_per_target_weights_scale_each_target_in_the_apf():
    sc = Scenario.custom(3, 3)
    policy = AllAdjust(sc, 1)
    policy.update(TWO_TARGETS)
    f = apf_forces(TWO_TARGETS, policy.target_weights, sc.apf, sc.sensing_range)
    # target 0 at 0.25 m (plateau, +1) with weight 1.0; target 1 at 0.3 m (+1) with 0.95
    np.testing.assert_allclose(f.attraction[0, 0], [1.0, 0.95], atol=1e-12)
    # (E, R) weights apply one weight to both
    f = apf_forces(TWO_TARGETS, np.full((1, 3), 0.95), sc.apf, sc.sensing_range)
    np.testing.assert_allclose(f.attraction[0, 0], [0.95, 0.95], atol=1e-12)
    with pytest.raises(ValueError, match="attraction_weight"):
        apf_forces(TWO_TARGETS, np.ones((1, 3, 2)), sc.apf, sc.sensing_range)


def test_controller_drives_with_the_per_target_weights():
    sc = Scenario.custom(3, 3)
    controller = Controller("all-adjust", sc, [episode_streams(0)])
    controller.act(TWO_TARGETS)
    np.testing.assert_allclose(controller.forces.attraction[0, 0], [1.0, 0.95], atol=1e-12)
    assert controller.weights.shape == (1, 3)  # the (E, R) view for traces and videos
    old = Controller("all-adjust", replace(sc, all_adjust=OLD), [episode_streams(0)])
    old.act(TWO_TARGETS)  # robot 2 is 0.224 m from target 1: crowded, one weight 0.95
    np.testing.assert_allclose(old.forces.attraction[0, 0], [0.95, 0.95], atol=1e-12)


def test_per_target_weight_follows_its_target():
    policy = default_policy(3, 3)
    policy.update(TWO_TARGETS)
    # next step target 1 is the nearest (0.1 m ahead-left), target 0 farther; nobody near
    moved = hand_readings(
        n_robots=3, n_targets=3, targets={(0, 0, 0): (0.4, 0.0), (0, 0, 1): (0.0, 0.2)}
    )
    policy.update(moved)
    np.testing.assert_allclose(policy.target_weights[0, 0], [1.0, 0.95, 1.0], rtol=1e-12)
    assert policy.weights[0, 0] == pytest.approx(0.95)  # now its nearest target's weight
    # target 1 leaves the range: its weight alone returns to 1.0
    policy.update(hand_readings(n_robots=3, n_targets=3, targets={(0, 0, 0): (0.4, 0.0)}))
    np.testing.assert_array_equal(policy.target_weights[0, 0], [1.0, 1.0, 1.0])


def test_nearest_target_weight():
    w = np.array([[[0.5, 0.7, 0.9], [0.5, 0.7, 0.9]]])
    r = hand_readings(
        n_robots=2, n_targets=3, targets={(0, 0, 1): (0.3, 0.0), (0, 0, 2): (0.0, 0.2)}
    )
    np.testing.assert_array_equal(nearest_target_weight(r, w), [[0.9, 1.0]])


def test_episodes_are_independent_under_the_default_reading():
    both = stack_episodes(CROWDED, NOTHING)
    policy = AllAdjust(Scenario.custom(2, 1), 2)
    for _ in range(3):
        w = policy.update(both)
    np.testing.assert_allclose(w, [[0.95, 1.0], [1.0, 1.0]], rtol=1e-12)


@pytest.mark.parametrize(
    ("field", "value"), [("rule", "sometimes"), ("scope", "team"), ("recovery", "never")]
)
def test_unknown_choices_are_refused(field, value):
    with pytest.raises(ConfigError, match=f"all_adjust.{field}"):
        Scenario.preset("1t2r", all_adjust=AllAdjustParams(**{field: value}))
