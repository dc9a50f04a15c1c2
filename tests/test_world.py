"""The composed MJCF world: name lookup, compiled geometry against the RobotSpec, start poses."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

import museum_mj
from museum_mj import RobotSpec, Scenario, make_batch
from museum_mj.sim.world import compile_world, start_poses

SIDES = ("left_wheel", "right_wheel")


def _joint_with(model: mujoco.MjModel, field: str, address: int) -> int:
    ids = np.flatnonzero(getattr(model, field) == address)
    assert len(ids) == 1, f"{len(ids)} joints at {field} {address}"
    return int(ids[0])


@pytest.mark.parametrize("n_robots,n_targets", [(1, 1), (2, 1), (3, 3), (8, 8), (1, 8), (8, 1)])
def test_every_index_resolves_to_the_named_element(n_robots, n_targets):
    sc = Scenario.custom(n_robots, n_targets)
    model, idx = compile_world(sc)
    assert idx.root_qpos.shape == idx.root_qvel.shape == (n_robots,)
    assert idx.wheel_qpos.shape == idx.wheel_qvel.shape == idx.wheel_ctrl.shape == (n_robots, 2)
    assert idx.target_mocap.shape == idx.target_geom.shape == (n_targets,)
    free, hinge = mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_HINGE
    for i in range(n_robots):
        p = f"robot_{i}"
        j = _joint_with(model, "jnt_qposadr", idx.root_qpos[i])
        assert model.joint(j).name == f"{p}/root/" and model.jnt_type[j] == free
        assert model.jnt_dofadr[j] == idx.root_qvel[i]
        # The free joint moves the chassis rigidly, and its pose is the chassis' pose.
        assert model.body_weldid[idx.chassis_body[i]] == model.jnt_bodyid[j]
        np.testing.assert_array_equal(model.body_pos[idx.chassis_body[i]], 0.0)
        np.testing.assert_array_equal(model.body_quat[idx.chassis_body[i]], [1, 0, 0, 0])
        for s, side in enumerate(SIDES):
            j = _joint_with(model, "jnt_qposadr", idx.wheel_qpos[i, s])
            assert model.joint(j).name == f"{p}/{side}" and model.jnt_type[j] == hinge
            assert model.jnt_dofadr[j] == idx.wheel_qvel[i, s]
            actuator = model.actuator(int(idx.wheel_ctrl[i, s]))
            assert actuator.name == f"{p}/{side}"
            assert actuator.trnid[0] == j  # the motor drives that very wheel
        assert model.body(int(idx.chassis_body[i])).name == f"{p}/chassis"
        assert model.geom(int(idx.chassis_geom[i])).name == f"{p}/chassis"
        assert model.geom(int(idx.weight_marker_geom[i])).name == f"{p}/weight_marker"
        assert model.geom(int(idx.sensing_range_geom[i])).name == f"{p}/sensing_range"
        for g in (idx.chassis_geom[i], idx.weight_marker_geom[i], idx.sensing_range_geom[i]):
            assert model.geom_bodyid[g] == idx.chassis_body[i]
    for j in range(n_targets):
        body = np.flatnonzero(model.body_mocapid == idx.target_mocap[j])
        assert len(body) == 1 and model.body(int(body[0])).name == f"target_{j}"
        assert model.geom(int(idx.target_geom[j])).name == f"target_{j}_person"
        assert model.geom(int(idx.waste_mark_geom[j])).name == f"target_{j}_waste_mark"
        for g in (idx.target_geom[j], idx.waste_mark_geom[j]):
            assert model.geom_bodyid[g] == body[0]
            # Targets touch nothing.
            assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0
    # Every robot's elements are distinct.
    for arr in (idx.root_qpos, idx.wheel_qpos, idx.wheel_ctrl, idx.chassis_body, idx.target_mocap):
        assert len(np.unique(arr)) == arr.size
    assert model.nu == 2 * n_robots and model.nmocap == n_targets
    for name in ("floor", "wall_north", "wall_south", "wall_east", "wall_west"):
        model.geom(name)
    model.camera("overview")


@pytest.mark.parametrize("n_robots,n_targets", [(1, 1), (8, 8), (4, 2), (2, 6)])
def test_model_compiles_and_steps(n_robots, n_targets):
    sc = Scenario.custom(n_robots, n_targets)
    batch = make_batch(sc, "mujoco", seeds=[0])
    batch.set_wheel_speeds(np.full((1, n_robots, 2), 5.0))
    start = batch.robot_poses()
    for _ in range(20):
        batch.step()
    assert batch.robot_poses().shape == (1, n_robots, 3)
    assert batch.target_positions().shape == (1, n_targets, 2)
    moved = np.linalg.norm(batch.robot_poses()[..., :2] - start[..., :2], axis=-1)
    assert np.all(moved > 0.05), moved


def test_compiled_geometry_matches_the_robot_spec():
    """Non-default numbers, so the check fails if a RobotSpec field were not written."""
    spec = RobotSpec(
        wheel_radius=0.025,
        axle_length=0.09,
        max_wheel_speed=12.0,
        chassis_radius=0.07,
        chassis_mass=0.6,
        wheel_mass=0.04,
        wheel_friction=0.8,
        wheel_armature=0.002,
        motor_gain=0.06,
        motor_torque_limit=0.12,
    )
    sc = Scenario.custom(3, 2, group="heterogeneous", robot=spec, sensing_range=0.6, arena_size=5.0)
    model, idx = compile_world(sc)
    default, default_idx = compile_world(Scenario.preset("1t2r"))
    assert sc.robots[0].max_wheel_speed == pytest.approx(12.0 * sc.fast_factor)
    for i, robot in enumerate(sc.robots):
        p = f"robot_{i}"
        for side, y in (
            ("left_wheel", robot.axle_length / 2),
            ("right_wheel", -robot.axle_length / 2),
        ):
            geom = model.geom(f"{p}/{side}")
            assert geom.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
            assert geom.size[0] == pytest.approx(robot.wheel_radius)
            assert geom.friction[0] == pytest.approx(robot.wheel_friction)
            body = model.body(f"{p}/{side}")
            np.testing.assert_allclose(body.pos, [0.0, y, robot.wheel_radius])
            assert body.mass[0] == pytest.approx(robot.wheel_mass)
            joint = model.joint(f"{p}/{side}")
            assert model.dof_armature[joint.dofadr[0]] == pytest.approx(robot.wheel_armature)
            np.testing.assert_allclose(joint.axis, [0.0, 1.0, 0.0])
            act = model.actuator(f"{p}/{side}")
            np.testing.assert_allclose(
                act.ctrlrange, [-robot.max_wheel_speed, robot.max_wheel_speed]
            )
            assert act.ctrllimited[0]
            np.testing.assert_allclose(
                act.forcerange, [-robot.motor_torque_limit, robot.motor_torque_limit]
            )
            assert act.gainprm[0] == pytest.approx(robot.motor_gain)
        chassis = model.geom(f"{p}/chassis")
        assert chassis.size[0] == pytest.approx(robot.chassis_radius)
        # The chassis body weighs the chassis geom plus the fixed casters: compared with a
        # default robot, it is heavier by exactly the chassis-mass difference.
        reference = default.body_mass[default_idx.chassis_body[0]]
        extra = model.body_mass[idx.chassis_body[i]] - reference
        assert extra == pytest.approx(robot.chassis_mass - RobotSpec().chassis_mass)
        assert model.body(f"{p}/left_wheel").parentid[0] == idx.chassis_body[i]
        assert model.geom(f"{p}/sensing_range").size[0] == pytest.approx(sc.sensing_range)
    # The fast robot's motors admit its higher speed, the others' do not.
    assert model.actuator("robot_0/left_wheel").ctrlrange[1] == pytest.approx(12.0 * 1.3)
    assert model.actuator("robot_1/left_wheel").ctrlrange[1] == pytest.approx(12.0)
    # The walls' inner faces are at +-half_size.
    half = sc.half_size
    for name, axis, sign in (
        ("wall_north", 1, 1),
        ("wall_south", 1, -1),
        ("wall_east", 0, 1),
        ("wall_west", 0, -1),
    ):
        wall = model.geom(name)
        assert wall.pos[axis] - sign * wall.size[axis] == pytest.approx(sign * half)
    assert model.opt.timestep == pytest.approx(sc.physics_dt)


def test_heterogeneous_preset_ctrlrange():
    model, idx = compile_world(Scenario.preset("3t3r", group="heterogeneous"))
    ranges = model.actuator_ctrlrange[idx.wheel_ctrl]  # (R, 2, 2)
    np.testing.assert_allclose(ranges[..., 1], [[13.0, 13.0], [10.0, 10.0], [10.0, 10.0]])
    np.testing.assert_allclose(ranges[..., 0], -ranges[..., 1])


def test_robot_rests_level_at_its_placed_pose():
    """The free joint addresses place the robot where asked: after settling it is still there."""
    sc = Scenario.preset("1t2r")
    batch = make_batch(sc, "mujoco", seeds=[0])
    poses = np.array([[[0.7, -0.4, 2.5], [-1.1, 0.9, -0.3]]])
    batch.reset(robot_poses=poses)
    np.testing.assert_allclose(batch.robot_poses(), poses, atol=1e-12)
    for _ in range(30):
        batch.step()
    np.testing.assert_allclose(batch.robot_poses(), poses, atol=2e-3)
    assert np.all(batch.robot_tilt() < 0.02)


@pytest.mark.parametrize(
    "sc",
    [
        Scenario.preset("1t2r"),
        Scenario.preset("3t3r", group="heterogeneous"),
        Scenario.custom(8, 1),
        Scenario.custom(10, 1),
        Scenario.custom(9, 1, robot=RobotSpec(chassis_radius=0.6)),
        Scenario.custom(4, 1, robot=RobotSpec(chassis_radius=0.1), start_clearance=0.3),
    ],
    ids=["1t2r", "3t3r-het", "8r", "10r", "full", "big-robots"],
)
def test_start_poses_never_overlap_and_lie_inside(sc):
    radius = max(r.chassis_radius for r in sc.robots)
    limit = sc.half_size - radius
    closest, nearest_wall = np.inf, np.inf
    for seed in range(300):
        poses = start_poses(sc, np.random.default_rng(seed))
        assert poses.shape == (sc.n_robots, 3)
        assert np.all(np.abs(poses[:, 2]) <= np.pi)
        nearest_wall = min(nearest_wall, float((limit - np.abs(poses[:, :2])).min()))
        if sc.n_robots > 1:
            d = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=-1)
            closest = min(closest, float(d[~np.eye(sc.n_robots, dtype=bool)].min()))
    # Footprints clear of each other by start_clearance, and of the walls.
    assert closest >= 2 * radius + sc.start_clearance - 1e-12, closest
    assert nearest_wall >= 0, nearest_wall


def test_start_poses_vary_and_follow_the_seed():
    sc = Scenario.preset("3t3r")
    a = start_poses(sc, np.random.default_rng(1))
    np.testing.assert_array_equal(a, start_poses(sc, np.random.default_rng(1)))
    assert not np.allclose(a, start_poses(sc, np.random.default_rng(2)))
    # Over many seeds the starts spread over the museum and all headings.
    all_poses = np.concatenate([start_poses(sc, np.random.default_rng(s)) for s in range(200)])
    assert all_poses[:, 0].min() < -1.5 and all_poses[:, 0].max() > 1.5
    assert all_poses[:, 1].min() < -1.5 and all_poses[:, 1].max() > 1.5
    assert all_poses[:, 2].min() < -3.0 and all_poses[:, 2].max() > 3.0


# qpos / qvel indexed by a literal integer (`qpos[7]`, `qpos[:, 0:3]`, `qvel[e, 6]`): the
# layout must come from WorldIndex, looked up by name.
_INDEXED = re.compile(r"q(?:pos|vel)\s*\[([^\]]*)\]")
_LITERAL = re.compile(r"^\s*-?\d+\s*(:\s*-?\d*\s*)?$|^\s*-?\d*\s*:\s*-?\d+\s*$")


def test_no_hard_coded_qpos_indices():
    package = Path(museum_mj.__file__).parent
    offenders = []
    for path in sorted(package.rglob("*.py")):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for match in _INDEXED.finditer(line):
                if any(_LITERAL.match(part) for part in match.group(1).split(",")):
                    offenders.append(f"{path.relative_to(package)}:{n}: {line.strip()}")
    assert not offenders, "literal qpos/qvel indices:\n" + "\n".join(offenders)


def test_qpos_guard_catches_literals():
    """The guard's patterns flag literal indices and let name-derived ones through."""

    def flagged(text: str) -> bool:
        return any(
            _LITERAL.match(part) for m in _INDEXED.finditer(text) for part in m.group(1).split(",")
        )

    for bad in ("data.qpos[7]", "qpos[:, 0:3]", "self._qvel[e, 6]", "qpos[..., 3:7]", "qpos[:7]"):
        assert flagged(bad), bad
    for good in ("qpos[:, adr]", "self._qpos[:, adr + 1]", "qvel[idx.root_qvel]", "qpos[:]"):
        assert not flagged(good), good
