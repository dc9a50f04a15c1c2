"""The all-adjust heuristic: x0.95 per crowded step down to 0.05, /0.95 per other step up to 1.

A step is crowded for a robot when it senses a target and another sensed robot lies within
0.40 m of that target (`robot_near_sensed_target`), measured in the robot's own frame.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from handmade import hand_readings, stack_episodes

from museum_mj import Scenario
from museum_mj.control.all_adjust import AllAdjust, robot_near_sensed_target
from museum_mj.sim.scenario import AllAdjustParams
from museum_mj.sim.sensing import sense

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
    p = AllAdjustParams()
    assert (p.decrease_ratio, p.robot_near_target, p.min_weight) == (0.95, 0.40, 0.05)
    return p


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
        Scenario.custom(2, 1, all_adjust=AllAdjustParams(decrease_ratio=0.5, min_weight=0.2)), 1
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
