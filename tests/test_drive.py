"""The drive law on hand-computed cases.

Documented law (control/drive.py): phi = atan2(Fy, Fx); yaw rate = turn_gain * phi;
v = v_max * min(|F| / force_saturation, 1) * max(cos phi, 0) with v_max = r * max_wheel_speed;
zero below min_force; wheels (left, right) = (v -+ yaw * L/2) / r, then saturated keeping
their ratio. Defaults: r = 0.03 m, L = 0.10 m, max wheel speed 10 rad/s (v_max 0.3 m/s),
turn_gain 4 1/s, min_force 0.05, force_saturation 1.5. Most cases below use the old
saturation 1.0 (`p` fixture), where v = v_max * min(|F|, 1) * max(cos phi, 0); the default
1.5 has its own tests at the end.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from handmade import hand_readings

from museum_mj import Scenario
from museum_mj.control.apf import apf_forces
from museum_mj.control.drive import drive
from museum_mj.sim.diffdrive import body_to_wheels
from museum_mj.sim.scenario import DriveParams

R_WHEEL, AXLE, W_MAX = 0.03, 0.10, 10.0


OLD = DriveParams(force_saturation=1.0)


@pytest.fixture
def p() -> DriveParams:
    """The old law, saturating at |F| = 1."""
    default = DriveParams()
    assert (default.turn_gain, default.min_force, default.force_saturation) == (4.0, 0.05, 1.5)
    robot = Scenario.preset("1t2r").robots[0]
    assert (robot.wheel_radius, robot.axle_length, robot.max_wheel_speed) == (R_WHEEL, AXLE, W_MAX)
    return OLD


def wheels_for(force, p, max_wheel_speed=W_MAX):
    """Wheel speeds (2,) of one robot for one force (2,)."""
    f = np.asarray(force, float)[None, None]
    out = drive(f, p, np.array([R_WHEEL]), np.array([AXLE]), np.array([max_wheel_speed]))
    assert out.shape == (1, 1, 2)
    return out[0, 0]


@pytest.mark.parametrize("magnitude", [1.0, 1.7, 25.0])
def test_straight_ahead_at_or_above_one_is_full_speed(p, magnitude):
    # min(|F|, 1) = 1, cos 0 = 1 -> v = 0.3 m/s, yaw 0 -> both wheels 0.3/0.03 = 10 rad/s
    np.testing.assert_allclose(wheels_for([magnitude, 0.0], p), [10.0, 10.0], rtol=1e-12)


def test_half_force_ahead_is_half_speed(p):
    # v = 0.3 * 0.5 = 0.15 m/s -> 0.15/0.03 = 5 rad/s
    np.testing.assert_allclose(wheels_for([0.5, 0.0], p), [5.0, 5.0], rtol=1e-12)


def test_small_heading_error_unsaturated(p):
    # |F| = 0.5 at phi = 0.1 rad: v = 0.3*0.5*cos(0.1) = 0.149250; yaw = 4*0.1 = 0.4 rad/s;
    # yaw*L/2 = 0.02 m/s -> left (0.149250-0.02)/0.03 = 4.3083, right 0.169250/0.03 = 5.6417
    phi = 0.1
    v = 0.3 * 0.5 * math.cos(phi)
    expected = [(v - 0.02) / 0.03, (v + 0.02) / 0.03]
    assert max(abs(w) for w in expected) < W_MAX  # below saturation
    force = 0.5 * np.array([math.cos(phi), math.sin(phi)])
    np.testing.assert_allclose(wheels_for(force, p), expected, rtol=1e-12)


def test_force_at_90_degrees_turns_in_place(p):
    # phi = pi/2: v = 0.3 * cos(pi/2) = 0; yaw = 4 * pi/2 = 2 pi rad/s;
    # wheels = -+ 2pi * 0.05 / 0.03 = -+ 10.472 rad/s -> saturated to -+ 10 (ratio -1 kept)
    raw = 2 * math.pi * 0.05 / 0.03
    assert raw > W_MAX
    np.testing.assert_allclose(wheels_for([0.0, 1.0], p), [-10.0, 10.0], atol=1e-12)
    np.testing.assert_allclose(wheels_for([0.0, -1.0], p), [10.0, -10.0], atol=1e-12)


def test_force_at_90_degrees_small_magnitude_unsaturated(p):
    # The yaw rate does not scale with |F|: |F| = 0.1 at +90 deg still wants 2 pi rad/s.
    np.testing.assert_allclose(wheels_for([0.0, 0.1], p), [-10.0, 10.0], atol=1e-12)
    # With a gentler gain the turn is not saturated: gain 1 -> yaw pi/2,
    # wheels -+ (pi/2)*0.05/0.03 = -+ 2.618 rad/s
    gentle = DriveParams(turn_gain=1.0, min_force=0.05, force_saturation=1.0)
    w = (math.pi / 2) * 0.05 / 0.03
    np.testing.assert_allclose(wheels_for([0.0, 0.1], gentle), [-w, w], atol=1e-12)


def test_saturation_keeps_the_ratio(p):
    # |F| = 1 at 45 deg: v = 0.3*cos(pi/4) = 0.212132; yaw = pi rad/s, yaw*L/2 = 0.157080;
    # raw wheels (0.055052/0.03, 0.369212/0.03) = (1.8351, 12.3071) -> scaled by 10/12.3071
    v = 0.3 * math.cos(math.pi / 4)
    half = math.pi * 0.05
    raw = np.array([(v - half) / 0.03, (v + half) / 0.03])
    expected = raw * (W_MAX / raw[1])
    got = wheels_for([math.cos(math.pi / 4), math.sin(math.pi / 4)], p)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    assert got[1] == pytest.approx(10.0)
    assert got[0] / got[1] == pytest.approx(raw[0] / raw[1], rel=1e-12)


def test_force_behind_never_drives_backwards(p):
    for force in ([-1.0, 0.0], [-1.0, 1e-3], [-1.0, -1e-3], [-0.7, 0.7], [-0.7, -0.7]):
        w = wheels_for(force, p)
        # v = v_max * max(cos phi, 0) = 0 for |phi| >= 90 deg: a pure spin, wl = -wr
        assert w[0] + w[1] == pytest.approx(0.0, abs=1e-12)
        assert abs(w[0]) == pytest.approx(10.0)  # |4*phi*0.05/0.03| >= 10.47 -> saturated


def test_below_min_force_stands_still(p):
    np.testing.assert_array_equal(wheels_for([0.04, 0.0], p), [0.0, 0.0])
    np.testing.assert_array_equal(wheels_for([0.0, -0.049], p), [0.0, 0.0])
    np.testing.assert_array_equal(wheels_for([0.0, 0.0], p), [0.0, 0.0])
    # at exactly min_force the robot moves: 0.3*0.05 = 0.015 m/s -> 0.5 rad/s
    np.testing.assert_allclose(wheels_for([0.05, 0.0], p), [0.5, 0.5], rtol=1e-12)


def test_faster_robot_is_faster_under_the_same_force(p):
    forces = np.array([[[1.0, 0.0], [1.0, 0.0]], [[0.5, 0.0], [0.5, 0.0]]])  # E=2, R=2
    out = drive(
        forces, p, np.array([R_WHEEL, R_WHEEL]), np.array([AXLE, AXLE]), np.array([13.0, 10.0])
    )
    # |F| = 1: v_max 0.03*13 = 0.39 m/s -> 13 rad/s; 0.3 m/s -> 10 rad/s
    np.testing.assert_allclose(out[0], [[13.0, 13.0], [10.0, 10.0]], rtol=1e-12)
    # |F| = 0.5: 6.5 and 5 rad/s
    np.testing.assert_allclose(out[1], [[6.5, 6.5], [5.0, 5.0]], rtol=1e-12)
    assert out[0, 0, 0] / out[0, 1, 0] == pytest.approx(1.3)


def test_heterogeneous_preset_robot0_is_13_rad_s(p):
    sc = Scenario.preset("1t2r", group="heterogeneous")
    speeds = np.array([r.max_wheel_speed for r in sc.robots])
    np.testing.assert_allclose(speeds, [13.0, 10.0])
    out = drive(
        np.array([[[2.0, 0.0], [2.0, 0.0]]]),
        sc.drive,
        np.array([r.wheel_radius for r in sc.robots]),
        np.array([r.axle_length for r in sc.robots]),
        speeds,
    )
    np.testing.assert_allclose(out[0], [[13.0, 13.0], [10.0, 10.0]], rtol=1e-12)


def test_body_to_wheels_formulas_and_round_trip():
    # v = 0.2 m/s, yaw = 1 rad/s: yaw*L/2 = 0.05 -> left 0.15/0.03 = 5, right 0.25/0.03 = 8.333
    w = body_to_wheels(np.array([[0.2]]), np.array([[1.0]]), np.array([R_WHEEL]), np.array([AXLE]))
    np.testing.assert_allclose(w[0, 0], [5.0, 0.25 / 0.03], rtol=1e-12)
    rng = np.random.default_rng(3)
    v = rng.uniform(-0.4, 0.4, (5, 3))
    yaw = rng.uniform(-6.0, 6.0, (5, 3))
    r = np.array([0.03, 0.02, 0.05])
    axle = np.array([0.10, 0.08, 0.12])
    w = body_to_wheels(v, yaw, r, axle)
    wl, wr = w[..., 0], w[..., 1]
    # unicycle: v = r (wr + wl)/2, yaw = r (wr - wl)/L
    np.testing.assert_allclose(r * (wr + wl) / 2, v, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(r * (wr - wl) / axle, yaw, rtol=1e-12, atol=1e-15)


def test_drive_is_per_robot_in_a_batch(p):
    forces = np.array([[[1.0, 0.0], [0.0, 1.0]], [[0.04, 0.0], [0.5, 0.0]]])
    out = drive(forces, p, np.full(2, R_WHEEL), np.full(2, AXLE), np.full(2, W_MAX))
    np.testing.assert_allclose(
        out, [[[10.0, 10.0], [-10.0, 10.0]], [[0.0, 0.0], [5.0, 5.0]]], atol=1e-12
    )


# --- the default saturation 1.5 ------------------------------------------------------------


@pytest.mark.parametrize(
    ("magnitude", "wheel"),
    [
        (0.5, 0.5 / 1.5 * 10.0),  # v = 0.3 * 0.5/1.5 = 0.1 m/s -> 3.333 rad/s
        (1.0, 1.0 / 1.5 * 10.0),  # 0.2 m/s -> 6.667 rad/s
        (1.5, 10.0),  # saturated: 0.3 m/s
        (3.0, 10.0),
    ],
)
def test_default_saturation_is_15(magnitude, wheel):
    p = DriveParams()
    assert p.force_saturation == 1.5
    np.testing.assert_allclose(wheels_for([magnitude, 0.0], p), [wheel, wheel], rtol=1e-12)


def test_weight_15_drives_faster_than_10_only_under_the_default_saturation():
    """On the attraction plateau (|attraction| = weight), the old law gives both learner
    weights 1.0 and 1.5 full speed; the default gives 1.0 two thirds of it."""
    sc = Scenario.preset("1t2r")
    readings = hand_readings(targets={(0, 0, 0): (0.3, 0.0)})  # 0.3 m ahead: plateau

    def wheel_speed(weight: float, p: DriveParams) -> float:
        w = np.full((1, 2), weight)
        force = apf_forces(readings, w, sc.apf, sc.sensing_range).total
        r = np.full(2, R_WHEEL)
        return float(drive(force, p, r, np.full(2, AXLE), np.full(2, W_MAX))[0, 0, 0])

    new = {w: wheel_speed(w, sc.drive) for w in (0.5, 1.0, 1.5)}
    old = {w: wheel_speed(w, OLD) for w in (0.5, 1.0, 1.5)}
    assert new[0.5] < new[1.0] < new[1.5] == pytest.approx(10.0)
    assert new[1.0] == pytest.approx(10.0 / 1.5)
    assert old[1.0] == old[1.5] == pytest.approx(10.0)  # the old law could not tell them apart
    assert old[0.5] == pytest.approx(5.0)


def test_min_force_is_independent_of_the_saturation():
    p = DriveParams(force_saturation=3.0)
    np.testing.assert_array_equal(wheels_for([0.049, 0.0], p), [0.0, 0.0])
    # at min_force: 0.3 * 0.05/3 = 0.005 m/s -> 0.1667 rad/s
    np.testing.assert_allclose(wheels_for([0.05, 0.0], p), [0.05 / 3 * 10] * 2, rtol=1e-12)


@pytest.mark.parametrize(("strength", "wheel"), [(1.0, 10.0 / 1.5), (1.5, 10.0), (None, 10.0)])
def test_wander_strength_sets_the_search_speed(strength, wheel):
    """A searching robot in the open drives at v_max * min(strength / force_saturation, 1);
    by default (None) the strength follows the saturation: top speed."""
    from museum_mj.control import Controller
    from museum_mj.sim.params import WanderParams
    from museum_mj.sim.seeding import episode_streams

    wander = WanderParams(turn_probability=0.0, strength=strength)  # keep heading 0: ahead
    sc = Scenario.preset("1t2r", wander=wander)
    controller = Controller("apf", sc, [episode_streams(0)])
    wheels = controller.act(hand_readings())  # nothing sensed: both robots search
    np.testing.assert_allclose(wheels[0], [[wheel, wheel], [wheel, wheel]], rtol=1e-12)
