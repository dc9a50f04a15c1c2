"""museum_mj.lab.separation on handmade sensor arrays and step views: the two separation
events, the step they happen at, which robot left, and censoring at the cap."""

from __future__ import annotations

import numpy as np
import pytest

from museum_mj.lab.separation import (
    BOTH,
    NONE,
    from_views,
    leaver_rank,
    robots_lost,
    target_lost,
)
from museum_mj.outcome import StepView
from museum_mj.sim.scenario import Scenario


def arrays(target_rows, robot_rows):
    """target_rows[t][e] = (robot 0 sees target, robot 1 sees it); robot_rows[t][e] = they see
    each other -> target_seen (T, E, 2, 1), robot_seen (T, E, 2, 2) (mutual, diagonal False)."""
    target_seen = np.array(target_rows, dtype=bool)[..., None]
    pair = np.array(robot_rows, dtype=bool)
    robot_seen = np.zeros(pair.shape + (2, 2), dtype=bool)
    robot_seen[..., 0, 1] = robot_seen[..., 1, 0] = pair
    return target_seen, robot_seen


# three encounters over 4 steps: 0 robot 1 loses the target at step 3 and the robots part at
# step 4; 1 both lose the target at step 2, still together; 2 never separates (censored)
TARGET = [
    [(1, 1), (1, 1), (1, 1)],
    [(1, 1), (0, 0), (1, 1)],
    [(1, 0), (0, 0), (1, 1)],
    [(1, 0), (0, 0), (1, 1)],
]
ROBOTS = [[1, 1, 1], [1, 1, 1], [1, 1, 1], [0, 1, 1]]


def test_target_lost_times_leavers_and_censoring():
    ev = target_lost(*arrays(TARGET, ROBOTS))
    assert ev.time.tolist() == [3, 2, 4]  # the third censored at the 4 steps recorded
    assert ev.observed.tolist() == [True, True, False]
    assert ev.leaver.tolist() == [1, BOTH, NONE]


def test_robots_lost_leaver_is_the_one_without_the_target():
    ev = robots_lost(*arrays(TARGET, ROBOTS))
    assert ev.time.tolist() == [4, 4, 4] and ev.observed.tolist() == [True, False, False]
    assert ev.leaver.tolist() == [1, NONE, NONE]


def test_robots_lost_ties_broken_by_the_distance_to_the_target():
    # both still see the target when they part (sensing range r, up to 2 r apart)
    target_seen, robot_seen = arrays([[(1, 1)], [(1, 1)]], [[1], [0]])
    assert robots_lost(target_seen, robot_seen).leaver.tolist() == [BOTH]
    distance = np.array([[[0.2, 0.2]], [[0.3, 0.45]]])  # (T, E, 2) m
    ev = robots_lost(target_seen, robot_seen, target_distance=distance)
    assert ev.time.tolist() == [2] and ev.leaver.tolist() == [1]


def test_leaver_rank_by_weight():
    leaver = np.array([0, 1, 0, BOTH, NONE])
    weights = np.array([[0.5, 1.5], [0.5, 1.5], [1.0, 1.0], [0.5, 1.0], [1.5, 0.5]])
    assert leaver_rank(leaver, weights).tolist() == ["low", "high", "equal", "both", "none"]


def test_from_views_resenses_the_poses():
    sc = Scenario.preset("1t2r")  # sensing range 0.5 m
    target = np.array([[[0.0, 0.0]]])  # (E, M, 2)

    def view(step, x0, x1):
        poses = np.array([[[x0, 0.0, 0.0], [x1, 0.0, 0.0]]])
        return StepView(
            step, 0.1 * step, poses, target, np.ones((1, 2)), np.zeros((1, 1)), np.zeros((1, 2, 2))
        )

    # robot 1 drifts away: loses the target at step 2 (0.55 m from it, 0.45 m from robot 0),
    # loses robot 0 at step 3 (0.6 m)
    events = from_views([view(1, 0.1, 0.3), view(2, 0.1, 0.55), view(3, 0.1, 0.7)], sc)
    assert events["target"].time.tolist() == [2] and events["target"].leaver.tolist() == [1]
    assert events["robots"].time.tolist() == [3] and events["robots"].leaver.tolist() == [1]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: target_lost(np.ones((3, 1, 3, 1), bool), np.ones((3, 1, 3, 3), bool)), "2 robots"),
        (lambda: target_lost(np.ones((0, 1, 2, 1), bool), np.ones((0, 1, 2, 2), bool)), "no steps"),
        (
            lambda: target_lost(np.ones((2, 1, 2, 1), bool), np.ones((2, 1, 2, 2), bool), target=1),
            "target 1 out of range",
        ),
        (
            lambda: target_lost(np.ones((2, 2, 1), bool), np.ones((2, 1, 2, 2), bool)),
            "(T, E, R, M)",
        ),
        (
            lambda: robots_lost(
                np.ones((2, 1, 2, 1), bool),
                np.ones((2, 1, 2, 2), bool),
                target_distance=np.ones((2, 1)),
            ),
            "target_distance must be",
        ),
        (lambda: leaver_rank(np.array([0, 1]), np.ones((3, 2))), "weights must be"),
        (lambda: from_views([], Scenario.preset("1t2r")), "no steps"),
    ],
)
def test_bad_input_is_a_one_line_value_error(call, message):
    with pytest.raises(ValueError, match=message) as info:
        call()
    assert "\n" not in str(info.value)
