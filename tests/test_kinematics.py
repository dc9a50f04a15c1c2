"""Wheel kinematics on both backends: the robots move as differential-drive unicycles.

With constant wheel speeds, after the motors' start-up transient, the forward speed must be
v = r (wr + wl) / 2 and the yaw rate r (wr - wl) / L (within 3 % on MuJoCo, 0.1 % on the
kinematic twin), pure rotation must keep the centre in place, an arc must have radius
(L / 2) (wr + wl) / (wr - wl), and commands beyond the limit are scaled with their ratio kept.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import (
    FAR_APART_1T2R,
    KINEMATICS_RTOL,
    measure_constant_wheels,
    relative_error,
    unicycle,
)
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from museum_mj import Scenario, make_backend
from museum_mj.sim.diffdrive import saturate

# Robot 1 faces -x, so that driving backwards takes it towards the centre.
STRAIGHT_POSES = np.array([[-1.5, -1.5, 0.0], [-1.5, 1.0, np.pi]])


def _circle_fit(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares (Kasa) circle through points (T, 2): centre (2,), radius."""
    a = np.column_stack([xy, np.ones(len(xy))])
    b = -(xy**2).sum(axis=1)
    (d, e, f), *_ = np.linalg.lstsq(a, b, rcond=None)
    centre = np.array([-d / 2, -e / 2])
    return centre, float(np.sqrt(centre @ centre - f))


def _to_frame(point: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """A world point in the frame of a robot at `pose` (x forward, y left)."""
    dx, dy = point - pose[:2]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.array([c * dx + s * dy, -s * dx + c * dy])


@pytest.mark.parametrize(
    "wheels",
    [
        [[8.0, 8.0], [-6.0, -6.0]],  # forwards and backwards
        [[10.0, 10.0], [3.0, 3.0]],  # the top speed and a slow one
    ],
)
def test_straight_line_speed(backend_name, sc_1t2r, wheels):
    motion = measure_constant_wheels(sc_1t2r, backend_name, np.array(wheels), STRAIGHT_POSES)
    v, _ = unicycle(sc_1t2r, np.array(wheels))
    rtol = KINEMATICS_RTOL[backend_name]
    err = relative_error(motion.speed, v)
    assert np.all(err <= rtol), f"speed {motion.speed} vs {v}: relative error {err}"
    # Equal wheels: no turning. Over the 3.2 s window the heading drifts less than 0.01 rad.
    heading_change = motion.poses[-1, :, 2] - motion.poses[0, :, 2]
    assert np.all(np.abs(heading_change) < 0.01), heading_change
    # ... and the path is a straight line along the start heading (no sideways drift).
    for i in range(sc_1t2r.n_robots):
        end = _to_frame(motion.poses[-1, i, :2], motion.start[i])
        assert abs(end[1]) < 0.01 * abs(end[0]), f"robot {i} drifted sideways: {end}"


@pytest.mark.parametrize(
    "wheels",
    [
        [[5.0, -5.0], [-7.0, 7.0]],  # clockwise and anticlockwise
        [[10.0, -10.0], [-2.0, 2.0]],
    ],
)
def test_pure_rotation(backend_name, sc_1t2r, wheels):
    motion = measure_constant_wheels(sc_1t2r, backend_name, np.array(wheels), FAR_APART_1T2R)
    _, yaw_rate = unicycle(sc_1t2r, np.array(wheels))
    rtol = KINEMATICS_RTOL[backend_name]
    err = relative_error(motion.yaw_rate, yaw_rate)
    assert np.all(err <= rtol), f"yaw rate {motion.yaw_rate} vs {yaw_rate}: error {err}"
    # The centre stays in place through the whole run, start-up included.
    drift = np.linalg.norm(motion.all_poses[..., :2] - motion.start[:, :2], axis=-1).max(axis=0)
    limit = 0.005 if backend_name == "mujoco" else 1e-9
    assert np.all(drift <= limit), f"centre moved {drift} m while spinning"
    # Opposite wheels spin in place: the robots really turned (more than half a turn here).
    assert np.all(np.abs(motion.poses[-1, :, 2] - motion.poses[0, :, 2]) > np.pi)


ARCS = [
    [[4.0, 8.0], [-7.0, -2.0]],  # tight left arc forwards; backwards arc
    [[7.0, 8.0], [9.0, 6.0]],  # wide left arc; wide right arc
    [[30.0, 15.0], [-12.0, -24.0]],  # beyond the limit: driven as (10, 5) and (-5, -10)
]


@pytest.mark.parametrize("wheels", ARCS)
def test_arc_speed_yaw_rate_and_radius(backend_name, sc_1t2r, wheels):
    commanded = np.array(wheels)
    driven = saturate(commanded, np.array([r.max_wheel_speed for r in sc_1t2r.robots]))
    motion = measure_constant_wheels(sc_1t2r, backend_name, commanded, FAR_APART_1T2R)
    v, yaw_rate = unicycle(sc_1t2r, driven)
    rtol = KINEMATICS_RTOL[backend_name]
    speed_err = relative_error(motion.speed, v)
    yaw_err = relative_error(motion.yaw_rate, yaw_rate)
    assert np.all(speed_err <= rtol), f"speed {motion.speed} vs {v}: error {speed_err}"
    assert np.all(yaw_err <= rtol), f"yaw rate {motion.yaw_rate} vs {yaw_rate}: error {yaw_err}"

    axle = np.array([r.axle_length for r in sc_1t2r.robots])
    left, right = driven[:, 0], driven[:, 1]
    radius = axle / 2 * (right + left) / (right - left)  # signed: + turns left (centre at +y)
    for i in range(sc_1t2r.n_robots):
        centre, fitted = _circle_fit(motion.poses[:, i, :2])
        err = abs(fitted - abs(radius[i])) / abs(radius[i])
        assert err <= rtol, f"robot {i}: fitted radius {fitted} vs {radius[i]} (error {err})"
        # The centre of the circle lies beside the robot, on the side it turns to.
        local = _to_frame(centre, motion.poses[0, i])
        assert abs(local[1] - radius[i]) <= rtol * abs(radius[i]), (i, local, radius[i])
        assert abs(local[0]) <= rtol * abs(radius[i]), (i, local, radius[i])


@pytest.mark.parametrize(
    "wheels",
    [
        [[8.0, 8.0], [-6.0, -6.0]],
        [[5.0, -5.0], [-7.0, 7.0]],
        *ARCS,
    ],
)
def test_mujoco_chassis_velocity_agrees(sc_1t2r, wheels):
    """A second measurement on MuJoCo: the free joint's velocity, in the robot frame."""
    commanded = np.array(wheels)
    driven = saturate(commanded, np.array([r.max_wheel_speed for r in sc_1t2r.robots]))
    poses = STRAIGHT_POSES if wheels[0][0] == wheels[0][1] else FAR_APART_1T2R
    motion = measure_constant_wheels(sc_1t2r, "mujoco", commanded, poses)
    v, yaw_rate = unicycle(sc_1t2r, driven)
    forward, lateral, turn = motion.chassis_velocity.mean(axis=0).T
    top = max(r.max_speed for r in sc_1t2r.robots)
    for measured, expected in ((forward, v), (turn, yaw_rate)):
        moving = expected != 0
        assert np.all(relative_error(measured[moving], expected[moving]) <= 0.03), (
            measured,
            expected,
        )
        assert np.all(np.abs(measured[~moving]) <= 0.03 * top), (measured, expected)
    # Wheels roll without much sideways slip: less than 3 % of the top speed.
    assert np.all(np.abs(lateral) <= 0.03 * top), lateral


def test_saturate_examples():
    limit = np.array([10.0])
    np.testing.assert_allclose(saturate(np.array([[30.0, 15.0]]), limit), [[10.0, 5.0]])
    np.testing.assert_allclose(saturate(np.array([[-30.0, 15.0]]), limit), [[-10.0, 5.0]])
    np.testing.assert_allclose(saturate(np.array([[-20.0, -40.0]]), limit), [[-5.0, -10.0]])
    np.testing.assert_array_equal(saturate(np.array([[3.0, -4.0]]), limit), [[3.0, -4.0]])
    np.testing.assert_array_equal(saturate(np.array([[10.0, -10.0]]), limit), [[10.0, -10.0]])
    # Each robot against its own limit, over a leading episode axis.
    w = np.array([[[30.0, 15.0], [30.0, 15.0]], [[1.0, 2.0], [0.0, -26.0]]])
    np.testing.assert_allclose(
        saturate(w, np.array([13.0, 10.0])),
        [[[13.0, 6.5], [10.0, 5.0]], [[1.0, 2.0], [0.0, -10.0]]],
    )


@given(
    w=hnp.arrays(
        np.float64,
        st.tuples(st.integers(1, 3), st.integers(1, 4), st.just(2)),
        elements=st.floats(-1e4, 1e4),
    ),
    limit=st.floats(0.1, 100.0),
    fast=st.floats(1.0, 3.0),
)
def test_saturate_properties(w, limit, fast):
    n = w.shape[1]
    limits = np.full(n, limit)
    limits[0] *= fast
    out = saturate(w, limits)
    assert out.shape == w.shape
    # Neither wheel exceeds its robot's limit.
    assert np.all(np.abs(out) <= limits[:, None] * (1 + 1e-12))
    peak = np.abs(w).max(axis=-1)
    inside = peak <= limits
    # Pairs within the limit pass unchanged ...
    np.testing.assert_array_equal(out[inside], w[inside])
    # ... the others are scaled by one factor in (0, 1): same signs, same ratio (turn radius),
    # with the faster wheel at the limit.
    over = ~inside
    scale = np.abs(out[over]).max(axis=-1) / peak[over]
    limit_of = np.broadcast_to(limits, peak.shape)
    np.testing.assert_allclose(np.abs(out[over]).max(axis=-1), limit_of[over])
    np.testing.assert_allclose(out[over], w[over] * scale[:, None], rtol=1e-12, atol=1e-12)
    assert np.all((scale > 0) & (scale <= 1))


def test_backend_saturates_commands(backend_name, sc_1t2r, sc_1t2r_het):
    sim = make_backend(sc_1t2r, backend=backend_name, seed=0)
    sim.set_wheel_speeds(np.array([[30.0, 15.0], [-40.0, -10.0]]))
    np.testing.assert_allclose(sim.batch.wheel_speeds[0], [[10.0, 5.0], [-10.0, -2.5]])
    sim.set_wheel_speeds(np.array([[-3.0, 4.0], [-30.0, 60.0]]))
    np.testing.assert_allclose(sim.batch.wheel_speeds[0], [[-3.0, 4.0], [-5.0, 10.0]])
    het = make_backend(sc_1t2r_het, backend=backend_name, seed=0)
    het.set_wheel_speeds(np.array([[30.0, 15.0], [30.0, 15.0]]))
    np.testing.assert_allclose(het.batch.wheel_speeds[0], [[13.0, 6.5], [10.0, 5.0]])


def test_mujoco_motor_commands_are_saturated(sc_1t2r_het):
    """The velocity servos receive the saturated commands, and their ctrlrange admits them."""
    sim = make_backend(sc_1t2r_het, backend="mujoco", seed=0)
    sim.set_wheel_speeds(np.array([[30.0, -15.0], [-100.0, 50.0]]))
    sim.step()
    batch = sim.batch
    ctrl = batch._ctrl[0][batch.index.wheel_ctrl]
    np.testing.assert_allclose(ctrl, [[13.0, -6.5], [-10.0, 5.0]])
    ctrlrange = batch.model.actuator_ctrlrange[batch.index.wheel_ctrl]
    np.testing.assert_allclose(ctrlrange[..., 1], [[13.0, 13.0], [10.0, 10.0]])
    assert np.all(np.abs(ctrl) <= ctrlrange[..., 1] * (1 + 1e-12))


def test_heterogeneous_fast_robot(backend_name, sc_1t2r_het):
    """Both robots commanded far beyond their limit: the fast one runs 1.3 times faster."""
    assert sc_1t2r_het.robots[0].max_wheel_speed == pytest.approx(
        sc_1t2r_het.fast_factor * sc_1t2r_het.robots[1].max_wheel_speed
    )
    wheels = np.array([[100.0, 100.0], [100.0, 100.0]])
    motion = measure_constant_wheels(sc_1t2r_het, backend_name, wheels, FAR_APART_1T2R)
    rtol = KINEMATICS_RTOL[backend_name]
    ratio = motion.speed[0] / motion.speed[1]
    assert ratio == pytest.approx(sc_1t2r_het.fast_factor, rel=rtol), motion.speed
    top = np.array([r.max_speed for r in sc_1t2r_het.robots])
    assert np.all(relative_error(motion.speed, top) <= rtol), (motion.speed, top)


def test_custom_robot_kinematics(backend_name):
    """Other wheel sizes and tracks: the model follows the RobotSpec, not built-in numbers."""
    from museum_mj import RobotSpec

    spec = RobotSpec(wheel_radius=0.025, axle_length=0.08, max_wheel_speed=12.0)
    sc = Scenario.custom(2, 1, robot=spec)
    wheels = np.array([[6.0, 9.0], [-8.0, 8.0]])
    motion = measure_constant_wheels(sc, backend_name, wheels, FAR_APART_1T2R)
    v, yaw_rate = unicycle(sc, wheels)
    rtol = KINEMATICS_RTOL[backend_name]
    assert relative_error(motion.speed[0], v[0]) <= rtol, (motion.speed, v)
    assert np.all(relative_error(motion.yaw_rate, yaw_rate) <= rtol), (motion.yaw_rate, yaw_rate)
