"""The APF force profiles on hand-placed objects, with hand-computed magnitudes.

Default profiles (scenario.APFParams, sensing range 0.5 m):
  target attraction: d/0.15 - 1 for d < 0.15; then min((d - 0.15)/0.10, (0.5 - d)/0.15)
      clipped to [0, 1] (ramp 0.15..0.25, plateau +1 on 0.25..0.35, fade 0.35..0.5);
  robot repulsion: 1.0 * clip((0.5 - d)/(0.5 - 0.2), 0, 1);
  wall repulsion: 1.5 * clip((0.3 - d)/(0.3 - 0.1), 0, 1).
Robot frame: x forward, y left.
"""

from __future__ import annotations

import numpy as np
import pytest
from handmade import hand_readings

from museum_mj import Scenario
from museum_mj.control.apf import apf_forces, repulsion_profile, target_attraction_profile
from museum_mj.sim.params import APFParams
from museum_mj.sim.sensing import Readings, sense


@pytest.fixture
def sc() -> Scenario:
    """museum_mj 0.1's attraction profile (fading from 0.35 m), whose every zone the hand
    cases below exercise; the default profile is tested on its own."""
    sc = Scenario.preset("1t2r", apf=APFParams(target_fade=0.35))
    a = sc.apf
    assert sc.sensing_range == 0.5
    assert (a.target_too_close, a.target_hold, a.target_fade) == (0.15, 0.25, 0.35)
    assert (a.robot_repulsion_full, a.robot_repulsion_range, a.robot_repulsion_gain) == (
        0.20,
        0.50,
        1.0,
    )
    assert (a.wall_repulsion_full, a.wall_repulsion_range, a.wall_repulsion_gain) == (
        0.10,
        0.30,
        1.5,
    )
    return sc


def forces(sc: Scenario, readings: Readings, weight: float | np.ndarray = 1.0):
    shape = readings.target_seen.shape[:2]
    w = np.broadcast_to(np.asarray(weight, float), shape)
    return apf_forces(readings, w, sc.apf, sc.sensing_range)


# --- the profiles themselves -------------------------------------------------------------


@pytest.mark.parametrize(
    ("d", "expected"),
    [
        (0.0, -1.0),  # 0/0.15 - 1
        (0.075, -0.5),  # 0.075/0.15 - 1
        (0.1, -1.0 / 3.0),  # 0.1/0.15 - 1
        (0.15, 0.0),  # ramp (0.15-0.15)/0.1 = 0
        (0.2, 0.5),  # ramp (0.2-0.15)/0.1 = 0.5; fade (0.5-0.2)/0.15 = 2
        (0.25, 1.0),  # ramp 1
        (0.3, 1.0),  # ramp 1.5, fade 1.33 -> clipped 1
        (0.35, 1.0),  # fade (0.5-0.35)/0.15 = 1
        (0.425, 0.5),  # fade 0.075/0.15 = 0.5
        (0.45, 1.0 / 3.0),  # fade 0.05/0.15 = 1/3
        (0.5, 0.0),  # fade 0 at the range
        (0.6, 0.0),  # beyond the range: clipped to 0
    ],
)
def test_target_attraction_profile(sc, d, expected):
    got = target_attraction_profile(np.array(d), sc.apf, sc.sensing_range)
    assert float(got) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("d", "expected"),
    [
        (0.0, 1.0),
        (0.1, 1.0),
        (0.2, 1.0),  # full zone d <= 0.2
        (0.35, 0.5),  # (0.5-0.35)/0.3
        (0.44, 0.2),  # (0.5-0.44)/0.3
        (0.5, 0.0),
        (0.7, 0.0),
    ],
)
def test_robot_repulsion_profile(sc, d, expected):
    a = sc.apf
    got = repulsion_profile(
        np.array(d), a.robot_repulsion_full, a.robot_repulsion_range, a.robot_repulsion_gain
    )
    assert float(got) == pytest.approx(expected, abs=1e-12)


# --- whole forces from readings ------------------------------------------------------------


def test_target_ahead_on_the_plateau_attracts_with_the_weight(sc):
    r = hand_readings(targets={(0, 0, 0): (0.3, 0.0)})
    for w in (0.5, 1.0, 1.5):
        f = forces(sc, r, w)
        np.testing.assert_allclose(f.attraction[0, 0], [w, 0.0], atol=1e-12)  # 1 * w along +x
        np.testing.assert_array_equal(f.robot_repulsion, 0.0)
        np.testing.assert_array_equal(f.wall_repulsion, 0.0)
        np.testing.assert_array_equal(f.total[0, 1], [0.0, 0.0])  # robot 1 senses nothing


def test_target_too_close_repels(sc):
    r = hand_readings(targets={(0, 0, 0): (0.1, 0.0)})
    f = forces(sc, r, 1.0)
    # 0.1/0.15 - 1 = -1/3 along the direction (+x) to the target
    np.testing.assert_allclose(f.attraction[0, 0], [-1.0 / 3.0, 0.0], atol=1e-12)
    f = forces(sc, r, 1.5)
    np.testing.assert_allclose(f.attraction[0, 0], [-0.5, 0.0], atol=1e-12)  # -1/3 * 1.5


@pytest.mark.parametrize(
    ("d", "magnitude"),
    [
        (0.45, 1.0 / 3.0),  # (0.5 - 0.45)/(0.5 - 0.35) = 0.05/0.15
        (0.425, 0.5),  # 0.075/0.15
    ],
)
def test_target_in_the_fade_zone(sc, d, magnitude):
    r = hand_readings(targets={(0, 0, 0): (d, 0.0)})
    np.testing.assert_allclose(forces(sc, r).attraction[0, 0], [magnitude, 0.0], atol=1e-12)


def test_target_on_the_left(sc):
    r = hand_readings(targets={(0, 0, 0): (0.0, 0.3)})
    np.testing.assert_allclose(forces(sc, r, 1.5).attraction[0, 0], [0.0, 1.5], atol=1e-12)


def test_target_on_a_diagonal_points_along_the_unit_direction(sc):
    # (0.18, 0.24): d = sqrt(0.0324 + 0.0576) = 0.3 -> magnitude 1, unit (0.6, 0.8)
    r = hand_readings(targets={(0, 0, 0): (0.18, 0.24)})
    np.testing.assert_allclose(forces(sc, r).attraction[0, 0], [0.6, 0.8], atol=1e-12)


def test_robot_repulsion_full_and_ramp(sc):
    r = hand_readings(robots={(0, 0, 1): (0.1, 0.0)})  # in the full zone, d <= 0.2
    np.testing.assert_allclose(forces(sc, r).robot_repulsion[0, 0], [-1.0, 0.0], atol=1e-12)
    r = hand_readings(robots={(0, 0, 1): (0.35, 0.0)})  # -(0.5-0.35)/(0.5-0.2) = -0.5
    np.testing.assert_allclose(forces(sc, r).robot_repulsion[0, 0], [-0.5, 0.0], atol=1e-12)
    r = hand_readings(robots={(0, 0, 1): (0.0, -0.35)})  # on the right: pushed left
    np.testing.assert_allclose(forces(sc, r).robot_repulsion[0, 0], [0.0, 0.5], atol=1e-12)


def test_robot_repulsion_does_not_depend_on_the_weight(sc):
    r = hand_readings(robots={(0, 0, 1): (0.35, 0.0)})
    for w in (0.05, 0.5, 1.5):
        np.testing.assert_allclose(forces(sc, r, w).robot_repulsion[0, 0], [-0.5, 0.0], atol=1e-12)


def test_wall_repulsion(sc):
    r = hand_readings(walls={(0, 0, 2): (0.2, 0.0)})
    # 1.5 * (0.3 - 0.2)/(0.3 - 0.1) = 1.5 * 0.5 = 0.75, pointing away from the wall
    np.testing.assert_allclose(forces(sc, r).wall_repulsion[0, 0], [-0.75, 0.0], atol=1e-12)
    r = hand_readings(walls={(0, 0, 0): (0.0, 0.05)})  # full zone: 1.5, pushed right
    np.testing.assert_allclose(forces(sc, r).wall_repulsion[0, 0], [0.0, -1.5], atol=1e-12)


def test_wall_repulsion_from_sense(sc):
    # Robot at x = 1.8 facing +x: the east wall face (x = 2) is 0.2 m ahead.
    poses = np.array([[[1.8, 0.0, 0.0], [-1.0, -1.0, 0.0]]])
    targets = np.array([[[-1.5, 1.5]]])
    r = sense(poses, targets, sc)
    f = forces(sc, r)
    np.testing.assert_allclose(f.wall_repulsion[0, 0], [-0.75, 0.0], atol=1e-12)
    np.testing.assert_array_equal(f.wall_repulsion[0, 1], [0.0, 0.0])  # 1 m from every wall
    # Facing north (yaw pi/2) the same wall is on the right (-y): pushed to the left (+y).
    poses[0, 0, 2] = np.pi / 2
    f = forces(sc, sense(poses, targets, sc))
    np.testing.assert_allclose(f.wall_repulsion[0, 0], [0.0, 0.75], atol=1e-12)


def test_contributions_add(sc):
    r = hand_readings(
        targets={(0, 0, 0): (0.3, 0.0)},  # attraction (+1, 0) * w
        robots={(0, 0, 1): (0.0, 0.35)},  # repulsion (0, -0.5)
        walls={(0, 0, 3): (-0.2, 0.0)},  # repulsion (+0.75, 0)
    )
    f = forces(sc, r, 1.5)
    np.testing.assert_allclose(f.attraction[0, 0], [1.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(f.robot_repulsion[0, 0], [0.0, -0.5], atol=1e-12)
    np.testing.assert_allclose(f.wall_repulsion[0, 0], [0.75, 0.0], atol=1e-12)
    # 1.5 + 0.75 = 2.25 along x, -0.5 along y
    np.testing.assert_allclose(f.total[0, 0], [2.25, -0.5], atol=1e-12)


def test_two_targets_add(sc):
    sc3 = Scenario.preset("3t3r", apf=APFParams(target_fade=0.35))
    # ahead at 0.3 (+1, 0), left at 0.2 (0, +0.5), behind at 0.45 (-1/3, 0); total (2/3, 0.5)
    r = hand_readings(
        n_robots=3,
        n_targets=3,
        targets={(0, 0, 0): (0.3, 0.0), (0, 0, 1): (0.0, 0.2), (0, 0, 2): (-0.45, 0.0)},
    )
    f = forces(sc3, r, 1.0)
    np.testing.assert_allclose(f.attraction[0, 0], [2.0 / 3.0, 0.5], atol=1e-12)


def test_unseen_objects_contribute_nothing(sc):
    # Positions are filled in but flagged unseen: a controller must ignore them.
    r = hand_readings(
        targets={(0, 0, 0): (0.3, 0.0)},
        robots={(0, 0, 1): (0.1, 0.0)},
        walls={(0, 0, 2): (0.05, 0.0)},
    )
    unseen = Readings(
        r.target_xy,
        np.zeros_like(r.target_seen),
        r.robot_xy,
        np.zeros_like(r.robot_seen),
        r.wall_xy,
        np.zeros_like(r.wall_seen),
    )
    f = forces(sc, unseen, 1.0)
    np.testing.assert_array_equal(f.total, 0.0)
    # and the zeroed positions sense() gives for far objects do not divide by zero
    poses = np.array([[[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]])
    f = forces(sc, sense(poses, np.array([[[-1.0, -1.0]]]), sc))
    np.testing.assert_array_equal(f.total, 0.0)


def test_attraction_is_linear_in_the_weight(sc):
    r = hand_readings(targets={(0, 0, 0): (0.2, 0.2)})
    # d = 0.2*sqrt(2) = 0.28284: plateau (ramp 1.33, fade 1.44), so magnitude 1 at 45 deg
    one = forces(sc, r, 1.0).attraction[0, 0]
    np.testing.assert_allclose(one, [np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)
    for w in (0.05, 0.5, 1.5, 3.0):
        np.testing.assert_allclose(forces(sc, r, w).attraction[0, 0], w * one, rtol=1e-15)


def test_from_sense_with_a_turned_robot(sc):
    # Robot 0 at the origin facing north (yaw pi/2); a target 0.3 m north is straight ahead,
    # robot 1 0.35 m west is on its left: attraction (1, 0), repulsion (0, -0.5).
    poses = np.array([[[0.0, 0.0, np.pi / 2], [-0.35, 0.0, 0.0]]])
    targets = np.array([[[0.0, 0.3]]])
    f = forces(sc, sense(poses, targets, sc), 1.0)
    np.testing.assert_allclose(f.attraction[0, 0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(f.robot_repulsion[0, 0], [0.0, -0.5], atol=1e-12)
    # robot 1 facing +x sees robot 0 0.35 m ahead: pushed back by 0.5;
    # the target at (0.35, 0.3) from it: d = 0.461 (fade (0.5-0.461)/0.15 = 0.26)
    np.testing.assert_allclose(f.robot_repulsion[0, 1], [-0.5, 0.0], atol=1e-12)
    d = np.hypot(0.35, 0.3)
    pull = (0.5 - d) / 0.15
    np.testing.assert_allclose(f.attraction[0, 1], pull * np.array([0.35, 0.3]) / d, atol=1e-12)


def test_batch_rows_equal_each_episode_alone(sc):
    rng = np.random.default_rng(7)
    E = 4
    poses = np.concatenate(
        [rng.uniform(-0.4, 0.4, (E, 2, 2)) + [[[1.5, 1.5]]], rng.uniform(-np.pi, np.pi, (E, 2, 1))],
        axis=-1,
    )
    targets = rng.uniform(-0.3, 0.3, (E, 1, 2)) + 1.5
    r = sense(poses, targets, sc)
    assert r.target_seen.any() and r.robot_seen.any() and r.wall_seen.any()
    weights = np.array([[0.5, 1.0], [1.5, 0.5], [1.0, 1.0], [0.05, 1.5]])
    batch = apf_forces(r, weights, sc.apf, sc.sensing_range)
    for e in range(E):
        alone = apf_forces(
            sense(poses[e : e + 1], targets[e : e + 1], sc),
            weights[e : e + 1],
            sc.apf,
            sc.sensing_range,
        )
        for part in ("attraction", "robot_repulsion", "wall_repulsion"):
            np.testing.assert_array_equal(getattr(batch, part)[e], getattr(alone, part)[0])


def test_robot_repulsion_range_follows_the_sensing_range():
    from museum_mj.sim.params import APFParams

    assert APFParams().robot_repulsion_range is None  # None: the sensing range
    wide = Scenario.preset("1t2r", sensing_range=0.6)
    assert wide.apf.robot_repulsion_range == 0.6
    # a robot 0.55 m ahead: sensed at 0.6 m, pushed with (0.6 - 0.55)/(0.6 - 0.2) = 0.125
    r = hand_readings(robots={(0, 0, 1): (0.55, 0.0)})
    np.testing.assert_allclose(forces(wide, r).robot_repulsion[0, 0], [-0.125, 0.0], atol=1e-12)
    # an explicit range stays: 0.5 m gives nothing at 0.55 m even with the wider sensor
    fixed = Scenario.preset("1t2r", sensing_range=0.6, apf=APFParams(robot_repulsion_range=0.5))
    np.testing.assert_array_equal(forces(fixed, r).robot_repulsion[0, 0], [0.0, 0.0])


def test_per_target_weights_scale_each_target():
    sc3 = Scenario.preset("3t3r", apf=APFParams(target_fade=0.35))
    # ahead at 0.3 (+1, 0), left at 0.2 (0, +0.5), behind at 0.45 (-1/3, 0)
    r = hand_readings(
        n_robots=3,
        n_targets=3,
        targets={(0, 0, 0): (0.3, 0.0), (0, 0, 1): (0.0, 0.2), (0, 0, 2): (-0.45, 0.0)},
    )
    w = np.ones((1, 3, 3))
    w[0, 0] = (1.5, 0.5, 0.0)
    f = apf_forces(r, w, sc3.apf, sc3.sensing_range)
    np.testing.assert_allclose(f.attraction[0, 0], [1.5, 0.25], atol=1e-12)
    # a per-target array of equal weights is the per-robot weight
    same = apf_forces(r, np.full((1, 3, 3), 0.7), sc3.apf, sc3.sensing_range)
    per_robot = apf_forces(r, np.full((1, 3), 0.7), sc3.apf, sc3.sensing_range)
    np.testing.assert_array_equal(same.attraction, per_robot.attraction)


def test_default_attraction_is_flat_to_the_edge_of_the_sensor():
    """target_fade None follows the sensing range: +1 from target_hold to the range."""
    sc = Scenario.preset("1t2r")
    assert sc.apf.target_fade == sc.sensing_range == 0.5
    d = np.array([0.1, 0.2, 0.25, 0.35, 0.45, 0.5])
    np.testing.assert_allclose(
        target_attraction_profile(d, sc.apf, sc.sensing_range),
        [-1 / 3, 0.5, 1.0, 1.0, 1.0, 1.0],
        atol=1e-12,
    )
    wider = Scenario.preset("1t2r", sensing_range=0.6)
    assert wider.apf.target_fade == 0.6
