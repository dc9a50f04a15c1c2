"""The local range sensor: hand-placed cases with exact expected readings.

Offsets are chosen exactly representable (0.3, 0.4 -> distance 0.5 = the range, ...) so the
boundary case is exact: an object at exactly the sensing range is seen.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BACKEND_NAMES
from hypothesis import given
from hypothesis import strategies as st

from museum_mj import Scenario, make_backend
from museum_mj.sim.sensing import WALLS, sense


@pytest.fixture
def sc() -> Scenario:
    sc = Scenario.preset("1t2r")
    assert sc.sensing_range == 0.5 and sc.half_size == 2.0
    return sc


def _sense(sc, poses, targets):
    return sense(np.asarray(poses, float)[None], np.asarray(targets, float)[None], sc)


def test_reading_shapes_and_wall_order(sc):
    sc3 = Scenario.preset("3t3r")
    poses = np.zeros((2, 3, 3))
    poses[..., 0] = [-1.0, 0.0, 1.0]
    readings = sense(poses, np.zeros((2, 3, 2)), sc3)
    assert readings.target_xy.shape == (2, 3, 3, 2)
    assert readings.target_seen.shape == (2, 3, 3)
    assert readings.robot_xy.shape == (2, 3, 3, 2)
    assert readings.robot_seen.shape == (2, 3, 3)
    assert readings.wall_xy.shape == (2, 3, 4, 2)
    assert readings.wall_seen.shape == (2, 3, 4)
    assert readings.target_seen.dtype == bool and readings.robot_seen.dtype == bool
    assert WALLS == ("north", "south", "east", "west")


def test_targets_inside_outside_and_on_the_boundary(sc):
    poses = [[0.0, 0.0, 0.0], [-1.0, -1.0, 0.0]]
    targets = [[0.3, 0.4]]  # robot 0: distance exactly 0.5 = the range
    r = _sense(sc, poses, targets)
    assert r.target_seen[0, 0, 0]
    np.testing.assert_array_equal(r.target_xy[0, 0, 0], [0.3, 0.4])
    # Robot 1 is sqrt(1.3^2 + 1.4^2) = 1.91 m away: not seen, and its reading zeroed.
    assert not r.target_seen[0, 1, 0]
    np.testing.assert_array_equal(r.target_xy[0, 1, 0], [0.0, 0.0])

    # Just inside and just outside the boundary.
    r = _sense(sc, [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]], [[0.0, 0.25]])
    assert r.target_seen[0, 0, 0]
    np.testing.assert_array_equal(r.target_xy[0, 0, 0], [0.0, 0.25])
    r = _sense(sc, [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]], [[0.0, 0.5 + 1e-9]])
    assert not r.target_seen[0, 0, 0]
    np.testing.assert_array_equal(r.target_xy[0, 0, 0], [0.0, 0.0])
    # Behind the robot counts as well: the sensor sees all around.
    r = _sense(sc, [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]], [[-0.5, 0.0]])
    assert r.target_seen[0, 0, 0]
    np.testing.assert_array_equal(r.target_xy[0, 0, 0], [-0.5, 0.0])
    assert r.n_targets_seen.tolist() == [[1, 0]]


def test_readings_are_in_the_robot_frame(sc):
    """Robot frame: x forward, y left. A robot facing +y sees a target at world +x on its
    right, (0, -d)."""
    poses = [[0.0, 0.0, np.pi / 2], [1.0, 0.0, np.pi]]
    targets = [[0.25, 0.0]]
    r = _sense(sc, poses, targets)
    np.testing.assert_allclose(r.target_xy[0, 0, 0], [0.0, -0.25], atol=1e-15)
    # Robot 1 faces -x: the target 0.75 m behind it at world -x is out of range; move it in.
    r = _sense(sc, poses, [[0.75, 0.0]])
    np.testing.assert_allclose(r.target_xy[0, 1, 0], [0.25, 0.0], atol=1e-15)
    np.testing.assert_allclose(r.target_xy[0, 0, 0], [0.0, 0.0])
    # Facing -y (yaw -pi/2), a target at world (+0.3, +0.4) is at (-0.4, +0.3).
    r = _sense(sc, [[0.0, 0.0, -np.pi / 2], [1.5, 1.5, 0.0]], [[0.3, 0.4]])
    np.testing.assert_allclose(r.target_xy[0, 0, 0], [-0.4, 0.3], atol=1e-15)
    assert r.target_seen[0, 0, 0]


def test_robots_see_each_other_symmetrically(sc):
    poses = [[0.0, 0.0, 0.0], [0.3, 0.4, np.pi]]  # exactly at the range
    r = _sense(sc, poses, [[1.5, 1.5]])
    assert r.robot_seen[0].tolist() == [[False, True], [True, False]]
    np.testing.assert_array_equal(r.robot_xy[0, 0, 1], [0.3, 0.4])
    # Robot 1 faces -x: robot 0, at world offset (-0.3, -0.4), is ahead and to its left.
    np.testing.assert_allclose(r.robot_xy[0, 1, 0], [0.3, 0.4], atol=1e-15)
    np.testing.assert_array_equal(r.robot_xy[0, [0, 1], [0, 1]], np.zeros((2, 2)))
    assert r.n_robots_seen.tolist() == [[1, 1]]
    # Apart by more than the range: neither sees the other, readings zeroed.
    r = _sense(sc, [[0.0, 0.0, 0.0], [0.3, 0.41, 1.0]], [[1.5, 1.5]])
    assert not r.robot_seen.any()
    np.testing.assert_array_equal(r.robot_xy, np.zeros_like(r.robot_xy))


@given(
    xy=st.lists(st.tuples(st.floats(-1.9, 1.9), st.floats(-1.9, 1.9)), min_size=3, max_size=3),
    yaw=st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3),
)
def test_robot_sensing_symmetric_property(xy, yaw):
    """Seeing is mutual and distances agree from both ends, whatever the headings."""
    sc = Scenario.preset("3t3r")
    poses = np.column_stack([np.array(xy), np.array(yaw)])
    r = sense(poses[None], np.zeros((1, 3, 2)), sc)
    seen = r.robot_seen[0]
    assert not seen.diagonal().any()
    np.testing.assert_array_equal(seen, seen.T)
    d = np.linalg.norm(r.robot_xy[0], axis=-1)
    np.testing.assert_allclose(d, d.T, atol=1e-12)
    true = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=-1)
    np.testing.assert_allclose(d[seen], true[seen], atol=1e-12)
    np.testing.assert_array_equal(d[~seen], 0.0)


def test_mutual_sensing_exactly_at_the_range(sc):
    """Pairs whose distance rounds to the range: seeing stays mutual (no last-bit asymmetry
    from computing the range in each robot's rotated frame), whatever the headings."""
    rng = np.random.default_rng(0)
    n = 20000
    a = rng.uniform(-1.0, 1.0, (n, 2))
    angle = rng.uniform(-np.pi, np.pi, n)
    b = a + sc.sensing_range * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    poses = np.zeros((n, 2, 3))
    poses[:, 0, :2], poses[:, 1, :2] = a, b
    poses[..., 2] = rng.uniform(-np.pi, np.pi, (n, 2))
    r = sense(poses, b[:, None, :], sc)  # robot 1 stands on the target
    np.testing.assert_array_equal(r.robot_seen[:, 0, 1], r.robot_seen[:, 1, 0])
    # A robot and a target at the same place are judged alike.
    np.testing.assert_array_equal(r.robot_seen[:, 0, 1], r.target_seen[:, 0, 0])
    assert r.target_seen[:, 1, 0].all()
    # Away from the last bits of the boundary, seen means within range.
    distance = np.linalg.norm(b - a, axis=-1)
    clear = np.abs(distance - sc.sensing_range) > 1e-12
    np.testing.assert_array_equal(r.robot_seen[clear, 0, 1], distance[clear] < sc.sensing_range)
    # Most pairs sit within rounding of the range, some on either side: the case is exercised.
    assert 0 < r.robot_seen[:, 0, 1].sum() < n


def test_walls_seen_only_near_walls(sc):
    # Robot 0 in the middle sees no wall; robot 1 sits 0.25 m from the east wall and
    # 0.5 m (exactly the range) from the north wall, facing +x.
    poses = [[0.0, 0.0, 0.0], [1.75, 1.5, 0.0]]
    r = _sense(sc, poses, [[0.0, 0.0]])
    assert r.wall_seen[0, 0].tolist() == [False, False, False, False]
    np.testing.assert_array_equal(r.wall_xy[0, 0], np.zeros((4, 2)))
    north, south, east, west = (WALLS.index(w) for w in ("north", "south", "east", "west"))
    seen = r.wall_seen[0, 1]
    assert seen[north] and seen[east] and not seen[south] and not seen[west]
    np.testing.assert_array_equal(r.wall_xy[0, 1, north], [0.0, 0.5])  # to its left
    np.testing.assert_array_equal(r.wall_xy[0, 1, east], [0.25, 0.0])  # ahead
    np.testing.assert_array_equal(r.wall_xy[0, 1, south], [0.0, 0.0])
    np.testing.assert_array_equal(r.wall_xy[0, 1, west], [0.0, 0.0])
    # Turned to face +y (north), the north wall is ahead and the east wall on the right.
    r = _sense(sc, [[0.0, 0.0, 0.0], [1.75, 1.5, np.pi / 2]], [[0.0, 0.0]])
    np.testing.assert_allclose(r.wall_xy[0, 1, north], [0.5, 0.0], atol=1e-15)
    np.testing.assert_allclose(r.wall_xy[0, 1, east], [0.0, -0.25], atol=1e-15)
    # Near the south-west corner: south and west walls.
    r = _sense(sc, [[-1.625, -1.875, 0.0], [0.0, 0.0, 0.0]], [[0.0, 0.0]])
    assert r.wall_seen[0, 0].tolist() == [False, True, False, True]
    np.testing.assert_array_equal(r.wall_xy[0, 0, south], [0.0, -0.125])
    np.testing.assert_array_equal(r.wall_xy[0, 0, west], [-0.375, 0.0])


def test_several_episodes_are_independent(sc):
    poses = np.array([[[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]], [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]])
    targets = np.array([[[0.3, 0.4]], [[0.9, 0.9]]])
    r = sense(poses, targets, sc)
    assert r.target_seen[:, :, 0].tolist() == [[True, False], [False, True]]
    np.testing.assert_allclose(r.target_xy[1, 1, 0], [-0.1, -0.1], atol=1e-15)


@pytest.mark.parametrize("backend", BACKEND_NAMES)
def test_sim_sense_agrees_with_sense(backend):
    sc = Scenario.preset("3t3r")
    sim = make_backend(sc, backend=backend, seed=5)
    # Place the robots close together so that they see each other.
    sim.reset(seed=5, robot_poses=np.array([[0.0, 0.0, 0.3], [0.3, 0.1, 2.0], [-0.2, 0.3, -1.0]]))
    sim.set_wheel_speeds(np.array([[3.0, 4.0], [-2.0, 2.0], [5.0, 5.0]]))
    for _ in range(20):
        sim.step()
    got = sim.sense()
    want = sense(sim.robot_poses()[None], sim.target_positions()[None], sc)
    for name in ("target_xy", "target_seen", "robot_xy", "robot_seen", "wall_xy", "wall_seen"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    assert got.robot_seen.any()
