"""The paper's measures on hand-built coverage and hand-built trajectories."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from museum_mj import Scenario
from museum_mj.metrics import EpisodeMetrics, free_robots, minimum_cover_size
from museum_mj.sim.sensing import Readings, sense


def coverage(*robots: set[int], n_targets: int = 3) -> np.ndarray:
    """(1, R, M) bool: robot r observes the targets in robots[r]."""
    c = np.zeros((1, len(robots), n_targets), bool)
    for r, seen in enumerate(robots):
        c[0, r, sorted(seen)] = True
    return c


@pytest.mark.parametrize(
    ("robots", "cover"),
    [
        (({0, 1}, {1}, {2}), 2),  # {0,1} by robot 0, {2} only by robot 2
        (({0, 1, 2}, {0, 1, 2}, {0, 1, 2}), 1),
        ((set(), set(), set()), 0),  # nothing observed: nothing to cover
        (({0}, {1}, {2}), 3),  # each target has its own robot
        (({1}, set(), set()), 1),  # unobserved targets 0 and 2 need no cover
        (({0}, {0}, {0}), 1),  # three observers of one target
        (({0, 1}, {1, 2}, {0, 2}), 2),  # any two robots cover all three
        (({0}, {0, 1, 2}, {2}), 1),  # robot 1 alone
        ((set(), {0, 2}, {1}), 2),
    ],
)
def test_minimum_cover_size_three_robots(robots, cover):
    assert minimum_cover_size(coverage(*robots)).tolist() == [cover]


def test_minimum_cover_where_greedy_fails():
    # 6 targets: robot 0 sees {0,1,2}, robot 1 {3,4,5}, robot 2 {0,1,3,4}. Greedy takes the
    # biggest set (robot 2, 4 targets) and then needs robots 0 and 1 for targets 2 and 5: 3.
    # The optimum is robots 0 and 1: 2.
    c = coverage({0, 1, 2}, {3, 4, 5}, {0, 1, 3, 4}, n_targets=6)
    assert minimum_cover_size(c).tolist() == [2]


def test_minimum_cover_batched_and_other_sizes():
    batch = np.concatenate(
        [coverage({0, 1}, {1}, {2}), coverage({0, 1, 2}, {0}, {1}), coverage(set(), set(), set())]
    )
    np.testing.assert_array_equal(minimum_cover_size(batch), [2, 1, 0])
    one = np.array([[[True]], [[False]]])  # 1 robot, 1 target, 2 episodes
    np.testing.assert_array_equal(minimum_cover_size(one), [1, 0])
    two = np.array([[[True], [True]]])  # 1t2r both observing
    np.testing.assert_array_equal(minimum_cover_size(two), [1])


def readings_from_coverage(cov: np.ndarray) -> Readings:
    """Readings whose target_seen is `cov` (E, R, M); the rest zeroed (metrics use only that)."""
    E, R, M = cov.shape
    return Readings(
        np.zeros((E, R, M, 2)),
        cov,
        np.zeros((E, R, R, 2)),
        np.zeros((E, R, R), bool),
        np.zeros((E, R, 4, 2)),
        np.zeros((E, R, 4), bool),
    )


def test_episode_metrics_over_a_hand_built_trajectory():
    # 3 robots, 3 targets, 4 steps (free: robots seeing no target; unneeded: 3 - cover):
    #   step 0: r0 {0,1}, r1 {1}, r2 {2}  observers (1,2,1): waste; 3 observed; free 0; cover 2
    #   step 1: nothing seen               observers (0,0,0): -;     0 observed; free 3; cover 0
    #   step 2: r0 {0},  r1 {},  r2 {2}   observers (1,0,1): -;     2 observed; free 1; cover 2
    #   step 3: all see all                observers (3,3,3): waste; 3 observed; free 0; cover 1
    steps = [
        coverage({0, 1}, {1}, {2}),
        coverage(set(), set(), set()),
        coverage({0}, set(), {2}),
        coverage({0, 1, 2}, {0, 1, 2}, {0, 1, 2}),
    ]
    m = EpisodeMetrics(1, 3, 3, control_dt=0.032)
    expected_observers = [[1, 2, 1], [0, 0, 0], [1, 0, 1], [3, 3, 3]]
    for cov, obs in zip(steps, expected_observers, strict=True):
        np.testing.assert_array_equal(m.record(readings_from_coverage(cov)), [obs])
    assert m.steps == 4
    assert m.waste_steps.tolist() == [2]
    assert m.waste_time_s[0] == pytest.approx(2 * 0.032)  # 0.064 s
    # targets observed (3 + 0 + 2 + 3)/4 = 2.0, i.e. 2/3 of the targets
    assert m.mean_targets_observed[0] == pytest.approx(2.0)
    assert m.targets_observed_fraction[0] == pytest.approx(2.0 / 3.0)
    # free robots (0 + 3 + 1 + 0)/4 = 1.0; unneeded (1 + 3 + 1 + 2)/4 = 1.75
    assert m.mean_free_robots[0] == pytest.approx(1.0)
    assert m.mean_unneeded_robots[0] == pytest.approx(1.75)


def test_episode_metrics_batch_rows_are_separate():
    # episode 0: two observers every step (waste); episode 1: one observer, then none
    m = EpisodeMetrics(2, 2, 1, control_dt=0.5)
    both = np.array([[[True], [True]], [[True], [False]]])
    none1 = np.array([[[True], [True]], [[False], [False]]])
    m.record(readings_from_coverage(both))
    m.record(readings_from_coverage(none1))
    m.record(readings_from_coverage(none1))
    np.testing.assert_array_equal(m.waste_steps, [3, 0])
    np.testing.assert_allclose(m.waste_time_s, [1.5, 0.0])  # 3 * 0.5
    np.testing.assert_allclose(m.mean_targets_observed, [1.0, 1 / 3])
    # unneeded: episode 0 cover 1 -> 2 - 1 = 1 each step; episode 1: 1, then 2, 2 -> 5/3
    np.testing.assert_allclose(m.mean_unneeded_robots, [1.0, 5 / 3])
    # free: episode 0 none (both observe); episode 1: 1, then 2, 2 -> 5/3
    np.testing.assert_allclose(m.mean_free_robots, [0.0, 5 / 3])


def test_episode_metrics_before_any_step():
    m = EpisodeMetrics(1, 2, 1, control_dt=0.032)
    assert m.steps == 0
    assert m.mean_targets_observed.tolist() == [0.0]
    assert m.mean_free_robots.tolist() == [0.0]
    assert m.mean_unneeded_robots.tolist() == [0.0]
    assert m.waste_time_s.tolist() == [0.0]


def test_metrics_from_sense_of_placed_robots():
    sc = Scenario.preset("1t2r")
    m = EpisodeMetrics(1, 2, 1, sc.control_dt)
    target = np.array([[[0.0, 0.0]]])
    # step 0: both robots 0.3 m from the target -> waste, 1 observed, free 0, unneeded 1
    m.record(sense(np.array([[[-0.3, 0.0, 0.0], [0.3, 0.0, np.pi]]]), target, sc))
    # step 1: robot 1 moved 0.6 m away -> one observer, free 1, unneeded 1
    m.record(sense(np.array([[[-0.3, 0.0, 0.0], [0.6, 0.0, np.pi]]]), target, sc))
    # step 2: both out of range -> nothing observed, free 2, unneeded 2
    m.record(sense(np.array([[[-0.6, 0.0, 0.0], [0.6, 0.0, np.pi]]]), target, sc))
    assert m.waste_steps.tolist() == [1]
    assert m.waste_time_s[0] == pytest.approx(0.032)
    assert m.mean_targets_observed[0] == pytest.approx(2 / 3)
    assert m.mean_free_robots[0] == pytest.approx((0 + 1 + 2) / 3)
    assert m.mean_unneeded_robots[0] == pytest.approx((1 + 1 + 2) / 3)


@pytest.mark.parametrize(
    ("robots", "free"),
    [
        (({0}, {1}, {2}), 0),  # every robot tracks a target
        (({0}, {0}, set()), 1),  # two robots on one target: neither is free, robot 2 is
        (({0, 1, 2}, set(), set()), 2),  # one robot sees all three targets
        ((set(), set(), set()), 3),
        (({0}, {0}, {0}), 0),  # three on one target: none free (but two unneeded)
    ],
)
def test_free_robots_are_those_without_a_target_in_range(robots, free):
    c = coverage(*robots)
    assert free_robots(c).tolist() == [free]
    # a free robot is never needed: unneeded >= free
    assert 3 - minimum_cover_size(c)[0] >= free


def test_free_robots_from_sense_of_placed_robots():
    """3 robots, 3 targets, hand placed in the museum (sensing range 0.5 m, boundary in)."""
    sc = Scenario.preset("3t3r")
    targets = np.array([[[0.0, 0.0], [1.5, 1.5], [-1.5, 1.5]]])
    cases = [
        # robots 0 and 1 both on target 0, robot 2 near no target: free 1, unneeded 2
        ([[-0.3, 0.0, 0.0], [0.3, 0.0, 0.0], [1.0, -1.0, 0.0]], 1, 2),
        # each robot on its own target: free 0, unneeded 0
        ([[-0.3, 0.0, 0.0], [1.5, 1.2, 0.0], [-1.5, 1.2, 0.0]], 0, 0),
        # robot 1 exactly 0.5 m from target 1 (in range): not free; robot 2 at 0.51 m: free
        ([[-0.3, 0.0, 0.0], [1.0, 1.5, 0.0], [-1.5, 0.99, 0.0]], 1, 1),
        # nobody near a target: all free
        ([[1.0, -1.0, 0.0], [-1.0, -1.0, 0.0], [0.0, -1.5, 0.0]], 3, 3),
    ]
    for poses, free, unneeded in cases:
        m = EpisodeMetrics(1, 3, 3, sc.control_dt)
        m.record(sense(np.array([poses]), targets, sc))
        assert m.mean_free_robots.tolist() == [free], poses
        assert m.mean_unneeded_robots.tolist() == [unneeded], poses


def test_unneeded_is_never_below_free_on_random_coverage():
    rng = np.random.default_rng(4)
    c = rng.random((500, 4, 3)) < 0.3
    free = free_robots(c)
    unneeded = 4 - minimum_cover_size(c)
    assert np.all(unneeded >= free)
    assert np.any(unneeded > free)  # and strictly above where robots share targets


def test_minimum_cover_scales_to_the_most_robots_a_scenario_allows():
    # MAX_ROBOTS (10) robots, 2 targets: robot 0 sees target 0, robot 1 target 1 -> cover 2.
    # Run in a child with a 1.5 GB address-space cap so the machine is never at risk.
    code = textwrap.dedent("""
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (3 * 2**29, 3 * 2**29))
        import numpy as np
        from museum_mj.metrics import minimum_cover_size
        from museum_mj.sim.scenario import MAX_ROBOTS
        c = np.zeros((1, MAX_ROBOTS, 2), bool)
        c[0, 0, 0] = c[0, 1, 1] = True
        print(int(minimum_cover_size(c)[0]))
    """)
    try:
        res = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=20
        )
    except subprocess.TimeoutExpired:
        pytest.fail("minimum_cover_size with MAX_ROBOTS robots took over 20 s")
    assert res.returncode == 0, res.stderr[-300:]
    assert res.stdout.split() == ["2"]
