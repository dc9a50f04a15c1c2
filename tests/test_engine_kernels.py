"""The compiled engine's building blocks (issue 14) against the NumPy reference.

Per function on the same inputs: readings (`sim.sensing.sense`), the APF vector's three parts
(`control.apf.apf_forces`) and wheel speeds (`control.drive.drive`) agree within 1e-12 on a
few hundred randomised episodes of each preset and group, and on hand-placed edge cases: an
object exactly at the sensing range, robots touching, a robot as far into a wall as the twin's
clamp lets it (centre one chassis radius from the face), a target on a robot (d = 0), objects
on the profiles' knots and per-target weights. What each robot sees agrees exactly.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("warp", reason="warp-lang is not installed: the compiled engine needs it")

from museum_mj import Scenario  # noqa: E402
from museum_mj.control.apf import apf_forces  # noqa: E402
from museum_mj.control.drive import drive  # noqa: E402
from museum_mj.engine import arrays as engine  # noqa: E402
from museum_mj.engine.geometry import square_walls  # noqa: E402
from museum_mj.sim.arena import nearest_on_segments  # noqa: E402
from museum_mj.sim.params import APFParams  # noqa: E402
from museum_mj.sim.sensing import Readings, sense, wall_points  # noqa: E402

TOL = 1e-12
FADING = APFParams(target_fade=0.35)  # museum_mj 0.1's profile: every zone of the attraction
CASES = [(name, group) for name in ("1t2r", "3t3r") for group in ("homogeneous", "heterogeneous")]


def random_state(sc: Scenario, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Poses (n, R, 3) and targets (n, M, 2) inside the twin's limits: a third of the
    episodes crowded near the centre, a third pressed towards the walls, targets spread
    around the robots so that every profile zone is sensed."""
    rng = np.random.default_rng(seed)
    limit = sc.half_size - sc.robot_values("chassis_radius")[None, :, None]
    xy = rng.uniform(-1.0, 1.0, (n, sc.n_robots, 2)) * limit
    xy[: n // 3] *= 0.1
    walled = slice(n // 3, 2 * n // 3)
    xy[walled] = np.sign(xy[walled]) * (limit - rng.uniform(0.0, 0.4, xy[walled].shape))
    poses = np.concatenate([xy, rng.uniform(-np.pi, np.pi, (n, sc.n_robots, 1))], axis=-1)
    near = xy[:, np.arange(sc.n_targets) % sc.n_robots]
    targets = np.clip(near + rng.uniform(-0.6, 0.6, near.shape), -sc.half_size, sc.half_size)
    return poses, targets


def engine_readings(sc: Scenario, poses: np.ndarray, targets: np.ndarray) -> Readings:
    got, n_seen = engine.sense(poses, targets, square_walls(sc.half_size), sc.sensing_range)
    np.testing.assert_array_equal(n_seen, got.target_seen.sum(axis=-1))
    return got


def assert_readings_equal(got: Readings, want: Readings) -> None:
    for kind in ("target", "robot", "wall"):
        np.testing.assert_array_equal(getattr(got, f"{kind}_seen"), getattr(want, f"{kind}_seen"))
        np.testing.assert_allclose(
            getattr(got, f"{kind}_xy"), getattr(want, f"{kind}_xy"), rtol=0, atol=TOL
        )


def assert_forces_close(sc: Scenario, readings: Readings, weight: np.ndarray) -> np.ndarray:
    """Each APF part of the engine against the reference; returns the reference's total."""
    want = apf_forces(readings, weight, sc.apf, sc.sensing_range)
    got = engine.apf_forces(readings, weight, sc.apf, sc.sensing_range)
    for part in ("attraction", "robot_repulsion", "wall_repulsion"):
        np.testing.assert_allclose(getattr(got, part), getattr(want, part), rtol=0, atol=TOL)
    return want.total


def assert_wheels_close(sc: Scenario, force: np.ndarray) -> None:
    per_robot = [sc.robot_values(k) for k in ("wheel_radius", "axle_length", "max_wheel_speed")]
    want = drive(force, sc.drive, *per_robot)
    np.testing.assert_allclose(engine.drive(force, sc.drive, *per_robot), want, rtol=0, atol=TOL)


def check_all(sc: Scenario, poses, targets, weight=None) -> Readings:  # noqa: ANN001
    """Readings, forces and wheels of one hand-placed episode; returns the engine's readings."""
    poses, targets = np.asarray(poses, float)[None], np.asarray(targets, float)[None]
    weight = np.ones((1, sc.n_robots)) if weight is None else np.asarray(weight, float)[None]
    want = sense(poses, targets, sc)
    got = engine_readings(sc, poses, targets)
    assert_readings_equal(got, want)
    assert_wheels_close(sc, assert_forces_close(sc, want, weight))
    return got


def _glibc_version() -> tuple[int, ...]:
    name, version = platform.libc_ver()
    return tuple(int(v) for v in version.split(".")[:2]) if name == "glibc" else ()


@pytest.mark.skipif(_glibc_version() < (2, 35), reason="np.hypot is the C library's: glibc 2.35+")
def test_hypot_is_glibcs_bit_for_bit():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-2.0, 2.0, (100_000, 2)) * 10.0 ** rng.integers(-12, 2, (100_000, 2))
    xy[:100, 1] = 0.0  # a zero leg, both zero, equal legs, subnormal and huge legs
    xy[100:200] = 0.0
    xy[200:300, 1] = xy[200:300, 0]
    xy[300:400] *= 1e-310
    xy[400:500] *= 1e300
    np.testing.assert_array_equal(engine.hypot(xy), np.hypot(xy[:, 0], xy[:, 1]))


@pytest.mark.parametrize(("name", "group"), CASES)
def test_readings_match_the_reference(name, group):
    sc = Scenario.preset(name, group)
    poses, targets = random_state(sc, 300, seed=1)
    want = sense(poses, targets, sc)
    assert_readings_equal(engine_readings(sc, poses, targets), want)
    for kind in ("target", "robot", "wall"):  # every kind is both seen and unseen somewhere
        assert 0.05 < getattr(want, f"{kind}_seen").mean() < 0.95


@pytest.mark.parametrize("apf", [APFParams(), FADING], ids=["flat", "fading"])
@pytest.mark.parametrize("per_target", [False, True], ids=["per-robot", "per-target"])
@pytest.mark.parametrize(("name", "group"), CASES)
def test_forces_match_the_reference(name, group, per_target, apf):
    sc = Scenario.preset(name, group, apf=apf)
    poses, targets = random_state(sc, 300, seed=2)
    shape = (300, sc.n_robots, sc.n_targets) if per_target else (300, sc.n_robots)
    weight = np.random.default_rng(3).choice([0.0, 0.5, 1.0, 1.5], shape)
    assert_forces_close(sc, sense(poses, targets, sc), weight)


@pytest.mark.parametrize(("name", "group"), CASES)
def test_wheel_speeds_match_the_reference(name, group):
    sc = Scenario.preset(name, group)
    poses, targets = random_state(sc, 300, seed=4)
    weight = np.random.default_rng(5).choice([0.5, 1.0, 1.5], (300, sc.n_robots))
    apf_total = assert_forces_close(sc, sense(poses, targets, sc), weight)
    rng = np.random.default_rng(6)
    angle = rng.uniform(-np.pi, np.pi, apf_total.shape[:2])
    size = rng.choice([0.0, sc.drive.min_force, sc.drive.force_saturation, 0.01, 0.7, 3.0],
                      angle.shape)  # fmt: skip
    random_force = np.stack([size * np.cos(angle), size * np.sin(angle)], axis=-1)
    behind = np.array([-1.0, 0.0])  # straight behind: the full turn, no forward speed
    assert_wheels_close(sc, np.concatenate([apf_total, random_force, behind + 0 * apf_total]))


def test_objects_exactly_at_the_sensing_range_are_seen_mutually():
    sc = Scenario.preset("3t3r")
    assert sc.sensing_range == 0.5 and sc.half_size == 2.0
    poses = [[0.25, -0.5, 0.3], [0.25, -1.0, -2.0], [-1.5, 1.5, 1.0]]
    beyond = np.nextafter(0.75, 1.0)  # 0.5 m plus one ulp from robot 0
    got = check_all(sc, poses, [[0.75, -0.5], [beyond, -0.5], [0.55, -0.1]])
    assert got.target_seen[0, 0, 0] and not got.target_seen[0, 0, 1]
    assert got.robot_seen[0, 0, 1] and got.robot_seen[0, 1, 0]  # 0.5 m apart, both ways
    assert got.wall_seen[0, 2].tolist() == [True, False, False, True]  # north and west at 0.5 m


def test_objects_within_ulps_of_the_sensing_range_are_seen_as_the_reference_sees_them():
    """The engine decides by the offset's square away from the boundary and by `hypot` only
    near it; a few ulp either side of the range it must still agree with the reference."""
    sc = Scenario.preset("3t3r")
    rng = np.random.default_rng(8)
    poses = np.zeros((400, 3, 3))
    poses[:, :, :2] = [[-1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]
    poses[:, :, 2] = rng.uniform(-np.pi, np.pi, (400, 3))
    angle = rng.uniform(-np.pi, np.pi, (400, 3))
    reach = sc.sensing_range * (1.0 + rng.integers(-4, 5, (400, 3)) * 2.0**-52)
    poses[:, 1, :2] = poses[:, 0, :2] + reach[:, 2, None] * np.stack(
        [np.cos(angle[:, 2]), np.sin(angle[:, 2])], axis=-1
    )
    targets = poses[:, :, :2] + reach[..., None] * np.stack([np.cos(angle), np.sin(angle)], -1)
    want = sense(poses, targets, sc)
    assert_readings_equal(engine_readings(sc, poses, targets), want)
    assert 0.2 < want.target_seen[:, np.arange(3), np.arange(3)].mean() < 0.8
    assert 0.2 < want.robot_seen[:, 0, 1].mean() < 0.8


def test_robots_touching_and_on_top_of_each_other():
    sc = Scenario.preset("3t3r", "heterogeneous")
    touch = 2 * sc.robots[0].chassis_radius
    poses = [[0.0, 0.0, 0.0], [touch, 0.0, np.pi], [touch / 2, touch * np.sqrt(0.75), 1.0]]
    got = check_all(sc, poses, [[1.0, 1.0], [-1.0, 1.0], [0.0, -1.0]])
    assert got.robot_seen[0].sum() == 6
    check_all(sc, [[0.3, 0.3, 0.0], [0.3, 0.3, 1.0], [0.3, 0.3, -1.0]], [[0.3, 0.5]] * 3)


def test_robots_on_the_walls_and_in_the_corners():
    sc = Scenario.preset("3t3r")
    limit = sc.half_size - sc.robot_values("chassis_radius")  # the twin's clamp
    poses = [[limit[0], limit[0], 0.7], [-limit[1], 0.3, np.pi], [0.1, -limit[2], -np.pi / 2]]
    got = check_all(sc, poses, [[1.8, 1.9], [-1.9, 0.2], [0.0, -1.9]])
    np.testing.assert_array_equal(got.wall_seen[0].sum(axis=-1), [2, 1, 1])


def test_a_target_on_a_robot_and_targets_on_the_knots():
    sc = Scenario.preset("3t3r", apf=FADING)
    poses = [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [-1.0, -1.0, 2.0]]  # robot 1 at robot_full
    got = check_all(sc, poses, [[0.0, 0.0], [0.0, 0.25], [-0.15, 0.0]])
    assert got.target_seen[0, 0].all()  # at d = 0, d = target_hold and d = target_too_close
    check_all(sc, poses, [[0.0, 0.35], [-1.0, -1.0], [0.5, 0.0]])  # target_fade and the range
    check_all(Scenario.preset("1t2r"), poses[:2], [[0.25, 0.0]])


def test_per_target_weights_follow_their_target():
    sc = Scenario.preset("3t3r")
    poses = [[0.0, 0.0, 0.5], [1.0, 1.0, 0.0], [-1.0, -1.0, 0.0]]
    targets = [[0.3, 0.0], [0.0, 0.3], [-0.3, -0.05]]
    weight = [[0.0, 1.5, 0.5], [1.0, 1.0, 1.0], [0.5, 0.5, 0.5]]
    check_all(sc, poses, targets, weight)
    with pytest.raises(ValueError, match="attraction_weight"):
        engine.apf_forces(sense(np.asarray(poses)[None], np.asarray(targets)[None], sc),
                          np.ones((1, 3, 2)), sc.apf, sc.sensing_range)  # fmt: skip


def test_wall_segments_give_the_squares_wall_points_and_project_elsewhere():
    rng = np.random.default_rng(7)
    inside = rng.uniform(-2.0, 2.0, (2000, 2))
    walls = square_walls(2.0)
    poses = np.concatenate([inside, np.zeros((2000, 1))], axis=-1)[:, None]
    want = wall_points(poses, Scenario.preset("1t2r"))[:, 0]  # the 4 m square
    np.testing.assert_array_equal(engine.nearest_points(inside, walls), want)
    segments = rng.uniform(-2.0, 2.0, (50, 4))
    segments[:5, 3] = segments[:5, 1]  # parallel to x, to y, and single points
    segments[5:10, 2] = segments[5:10, 0]
    segments[10:12, 2:] = segments[10:12, :2]
    got = engine.nearest_points(inside, segments)
    np.testing.assert_array_equal(got, nearest_on_segments(inside, segments))  # the reference's
    a, e = segments[:, :2], segments[:, 2:] - segments[:, :2]
    length2 = np.maximum((e * e).sum(-1), 1e-300)
    t = np.clip((((inside[:, None] - a) * e).sum(-1)) / length2, 0.0, 1.0)
    np.testing.assert_allclose(got, a + t[..., None] * e, rtol=0, atol=TOL)


def test_warp_prints_nothing_when_it_compiles_or_loads(tmp_path):
    """The command-line tools promise one-line output: a cold compile (an empty kernel cache)
    and a cached load of the engine print nothing, on stdout or stderr."""
    code = "import numpy as np; from museum_mj.engine import arrays; arrays.hypot(np.ones((2, 2)))"
    env = {**os.environ, "WARP_CACHE_PATH": str(tmp_path)}
    for start in ("cold", "cached"):
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              env=env, timeout=300)  # fmt: skip
        assert done.returncode == 0, done.stderr
        assert (start, done.stdout, done.stderr) == (start, "", "")
    assert any(tmp_path.rglob("*.o")), "the first start did not compile into the given cache"
