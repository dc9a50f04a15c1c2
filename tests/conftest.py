"""Shared fixtures and helpers of the museum_mj test suite."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from museum_mj import Scenario, make_backend

BACKEND_NAMES = ("mujoco", "kinematic")
PRESET_NAMES = ("1t2r", "3t3r")
GROUP_NAMES = ("homogeneous", "heterogeneous")

# Relative tolerance of the measured wheel kinematics against the unicycle model.
KINEMATICS_RTOL = {"mujoco": 0.03, "kinematic": 0.001}

# Two robots of 1t2r far from each other and from the walls, both facing +x: in 100 control
# steps at the top speed of the fast robot (0.39 m/s) a robot covers 1.25 m, so neither meets
# a wall (faces at +-2 m) nor the other robot.
FAR_APART_1T2R = np.array([[-1.5, -1.5, 0.0], [-1.5, 1.0, 0.0]])


@pytest.fixture(params=BACKEND_NAMES)
def backend_name(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def sc_1t2r() -> Scenario:
    return Scenario.preset("1t2r", group="homogeneous")


@pytest.fixture
def sc_1t2r_het() -> Scenario:
    return Scenario.preset("1t2r", group="heterogeneous")


@dataclass(frozen=True)
class Motion:
    """What a run at constant wheel speeds measured, after the start-up transient.

    Attributes:
        start: (R, 3) the poses right after reset, before any step.
        poses: (T, R, 3) poses of the measured window (x, y, unwrapped yaw).
        all_poses: (skip + steps, R, 3) the poses after every step, transient included.
        speed: (R,) mean forward speed, m/s (signed: + along the heading).
        yaw_rate: (R,) mean yaw rate, rad/s.
        chassis_velocity: (T, R, 3) forward, lateral, yaw rate from the backend's
            `chassis_velocity()` (mujoco only, else None).
    """

    start: np.ndarray
    poses: np.ndarray
    all_poses: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray
    chassis_velocity: np.ndarray | None


def measure_constant_wheels(
    sc: Scenario,
    backend: str,
    wheel_speeds: np.ndarray,
    robot_poses: np.ndarray,
    steps: int = 100,
    skip: int = 30,
    seed: int = 1,
) -> Motion:
    """Drive every robot at constant (R, 2) wheel speeds and measure its motion from its poses.

    The first `skip` control steps (the motors' start-up transient) are discarded, then
    `steps` steps are measured. The forward speed is the arc length travelled per step: the
    displacement projected on the mean heading of the step (the chord of the arc), times
    h / sin(h) with h half the step's yaw change (exact for a circular arc). The yaw rate is
    the unwrapped yaw change over the window divided by its duration.
    """
    sim = make_backend(sc, backend=backend, seed=seed)
    sim.reset(seed=seed, robot_poses=robot_poses)
    start = sim.robot_poses()
    sim.set_wheel_speeds(np.asarray(wheel_speeds, dtype=float))
    poses, velocity = [], []
    for _ in range(skip + steps):
        sim.step()
        poses.append(sim.robot_poses())
        if backend == "mujoco":
            velocity.append(sim.batch.chassis_velocity()[0])
    all_poses = np.array(poses)
    p = all_poses[skip - 1 :].copy()  # the pose at the start of the window, then `steps` more
    p[..., 2] = np.unwrap(p[..., 2], axis=0)
    dt = sc.control_dt
    d_xy = np.diff(p[..., :2], axis=0)
    d_yaw = np.diff(p[..., 2], axis=0)
    mid = p[:-1, :, 2] + d_yaw / 2
    chord = d_xy[..., 0] * np.cos(mid) + d_xy[..., 1] * np.sin(mid)
    arc = chord / np.sinc(d_yaw / 2 / np.pi)  # np.sinc(x) = sin(pi x) / (pi x)
    speed = arc.sum(axis=0) / (steps * dt)
    yaw_rate = (p[-1, :, 2] - p[0, :, 2]) / (steps * dt)
    return Motion(
        start=start,
        poses=p,
        all_poses=all_poses,
        speed=speed,
        yaw_rate=yaw_rate,
        chassis_velocity=np.array(velocity[skip:]) if velocity else None,
    )


def unicycle(sc: Scenario, wheel_speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ideal (R,) forward speed v = r (wr + wl) / 2 and yaw rate r (wr - wl) / L."""
    w = np.asarray(wheel_speeds, dtype=float)
    r = np.array([robot.wheel_radius for robot in sc.robots])
    axle = np.array([robot.axle_length for robot in sc.robots])
    return r * (w[:, 1] + w[:, 0]) / 2, r * (w[:, 1] - w[:, 0]) / axle


def relative_error(measured: np.ndarray, expected: np.ndarray) -> np.ndarray:
    return np.abs(np.asarray(measured) - expected) / np.abs(expected)
