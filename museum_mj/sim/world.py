"""Compose the museum in MJCF: the arena, N prefixed robots, M mocap targets.

The arena and the robot each own their MJCF (assets/mjcf); robots are attached with
dm_control's PyMJCF so their names carry a prefix (`robot_0/left_wheel`), each on an
attachment frame with a free joint. Targets are mocap bodies on the root worldbody (a mocap
body inside an attached model does not compile) that touch nothing. Every element the code
uses is looked up by name in `WorldIndex`; nothing relies on qpos offsets.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from museum_mj.gl import rendering_disabled

with rendering_disabled():
    import mujoco
    from dm_control import mjcf
import numpy as np

from museum_mj.sim.arena import camera_poses, cell_centres, free, obstacle_array
from museum_mj.sim.scenario import ConfigError, RobotSpec, Scenario, start_grid

TARGET_RGBA = (0.95, 0.85, 0.15, 1.0)
TARGET_HALF_HEIGHT = 0.08  # m


def asset_dir() -> Path:
    """The MJCF folder: inside the installed package, else the checkout's assets/mjcf."""
    packaged = resources.files("museum_mj") / "_assets" / "mjcf"
    if packaged.is_dir():
        return Path(str(packaged))
    checkout = Path(__file__).resolve().parents[2] / "assets" / "mjcf"
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(f"museum_mj: MJCF assets not found in {packaged} or {checkout}")


def robot_prefix(i: int) -> str:
    return f"robot_{i}"


def target_name(j: int) -> str:
    return f"target_{j}"


def _configure_robot(robot: mjcf.RootElement, spec: RobotSpec, sensing_range: float) -> None:
    """Write a RobotSpec into one robot's MJCF."""
    r, half_axle = spec.wheel_radius, spec.axle_length / 2
    for side, y in (("left_wheel", half_axle), ("right_wheel", -half_axle)):
        body = robot.find("body", side)
        body.pos = [0.0, y, r]
        geom = robot.find("geom", side)
        geom.size = [r]
        visual = robot.find("geom", f"{side}_visual")
        visual.size = [r, visual.size[1]]
        geom.mass = spec.wheel_mass
        geom.friction = [spec.wheel_friction, 0.005, 0.0001]
        robot.find("joint", side).armature = spec.wheel_armature
        act = robot.find("actuator", side)
        act.kv = spec.motor_gain
        act.ctrlrange = [-spec.max_wheel_speed, spec.max_wheel_speed]
        act.forcerange = [-spec.motor_torque_limit, spec.motor_torque_limit]
    chassis = robot.find("geom", "chassis")
    chassis.size = [spec.chassis_radius, chassis.size[1]]
    chassis.mass = spec.chassis_mass
    chassis.rgba = list(spec.rgba)
    ring = robot.find("geom", "sensing_range")
    ring.size = [sensing_range, ring.size[1]]
    ring.rgba = [*spec.rgba[:3], 0.12]


def build_mjcf(sc: Scenario) -> mjcf.RootElement:
    """The museum's MJCF tree for a scenario (robots at the origin; poses are set at reset)."""
    root = asset_dir()
    arena = mjcf.from_path(str(root / "arena.xml"))
    arena.option.timestep = sc.physics_dt
    hx, hy = sc.museum.half
    arena.find("geom", "floor").size = [hx, hy, 0.05]
    for name, pos, size in (
        ("wall_north", [0, hy + 0.025], [hx + 0.05, 0.025]),
        ("wall_south", [0, -hy - 0.025], [hx + 0.05, 0.025]),
        ("wall_east", [hx + 0.025, 0], [0.025, hy + 0.05]),
        ("wall_west", [-hx - 0.025, 0], [0.025, hy + 0.05]),
    ):
        wall = arena.find("geom", name)
        wall.pos = [*pos, 0.075]
        wall.size = [*size, 0.075]
    for k, (cx, cy, lx, ly, yaw) in enumerate(obstacle_array(sc.museum)):
        arena.worldbody.add("geom", name=f"obstacle_{k}", dclass="wall", pos=[cx, cy, 0.075],
                            size=[lx, ly, 0.075], euler=[0, 0, yaw])  # fmt: skip
    for name, (pos, xyaxes) in camera_poses(sc.museum).items():
        camera = arena.find("camera", name)
        camera.pos = pos
        camera.xyaxes = [float(v) for v in xyaxes.split()]
    for i, spec in enumerate(sc.robots):
        robot = mjcf.from_path(str(root / "robot.xml"))
        robot.model = robot_prefix(i)
        _configure_robot(robot, spec, sc.sensing_range)
        frame = arena.attach(robot)
        frame.add("freejoint", name="root")
    for j in range(sc.n_targets):
        body = arena.worldbody.add("body", name=target_name(j), mocap=True, pos=[0, 0, 0])
        body.add(
            "geom",
            name=f"{target_name(j)}_person",
            type="cylinder",
            size=[sc.targets.radius, TARGET_HALF_HEIGHT],
            pos=[0, 0, TARGET_HALF_HEIGHT],
            rgba=list(TARGET_RGBA),
            contype=0,
            conaffinity=0,
            group=1,
        )
        body.add(
            "geom",
            name=f"{target_name(j)}_waste_mark",
            type="cylinder",
            size=[sc.targets.radius * 2.2, 0.002],
            pos=[0, 0, 0.004],
            rgba=[0.9, 0.1, 0.1, 0.0],
            contype=0,
            conaffinity=0,
            group=1,
        )
    return arena


@dataclass(frozen=True)
class WorldIndex:
    """Addresses of the elements the code uses, looked up by name in the compiled model.

    Arrays are per robot (R,) or per target (M,).
    """

    root_qpos: np.ndarray  # (R,) qpos address of each robot's free joint (x y z qw qx qy qz)
    root_qvel: np.ndarray  # (R,) qvel address of each free joint
    wheel_qpos: np.ndarray  # (R, 2) qpos address of the left and right wheel hinges
    wheel_qvel: np.ndarray  # (R, 2)
    wheel_ctrl: np.ndarray  # (R, 2) actuator index of the left and right wheel motors
    chassis_body: np.ndarray  # (R,) body id of each chassis
    target_mocap: np.ndarray  # (M,) mocap index of each target
    chassis_geom: np.ndarray  # (R,)
    weight_marker_geom: np.ndarray  # (R,)
    sensing_range_geom: np.ndarray  # (R,)
    target_geom: np.ndarray  # (M,)
    waste_mark_geom: np.ndarray  # (M,)


def _root_joint_name(i: int) -> str:
    # dm_control names a joint on an attachment frame by the frame's scope plus a trailing '/'.
    return f"{robot_prefix(i)}/root/"


def index_model(model: mujoco.MjModel, sc: Scenario) -> WorldIndex:
    """Look every element up by name; a missing name raises KeyError naming it."""

    def joint(name: str) -> mujoco._structs._MjModelJointViews:
        return model.joint(name)

    robots = range(sc.n_robots)
    targets = range(sc.n_targets)
    sides = ("left_wheel", "right_wheel")
    return WorldIndex(
        root_qpos=np.array([joint(_root_joint_name(i)).qposadr[0] for i in robots]),
        root_qvel=np.array([joint(_root_joint_name(i)).dofadr[0] for i in robots]),
        wheel_qpos=np.array(
            [[joint(f"{robot_prefix(i)}/{s}").qposadr[0] for s in sides] for i in robots]
        ),
        wheel_qvel=np.array(
            [[joint(f"{robot_prefix(i)}/{s}").dofadr[0] for s in sides] for i in robots]
        ),
        wheel_ctrl=np.array(
            [[model.actuator(f"{robot_prefix(i)}/{s}").id for s in sides] for i in robots]
        ),
        chassis_body=np.array([model.body(f"{robot_prefix(i)}/chassis").id for i in robots]),
        target_mocap=np.array([model.body(target_name(j)).mocapid[0] for j in targets]),
        chassis_geom=np.array([model.geom(f"{robot_prefix(i)}/chassis").id for i in robots]),
        weight_marker_geom=np.array(
            [model.geom(f"{robot_prefix(i)}/weight_marker").id for i in robots]
        ),
        sensing_range_geom=np.array(
            [model.geom(f"{robot_prefix(i)}/sensing_range").id for i in robots]
        ),
        target_geom=np.array([model.geom(f"{target_name(j)}_person").id for j in targets]),
        waste_mark_geom=np.array([model.geom(f"{target_name(j)}_waste_mark").id for j in targets]),
    )


@functools.lru_cache(maxsize=8)
def _mjcf_source(sc: Scenario) -> tuple[str, dict[str, bytes]]:
    root = build_mjcf(sc)
    return root.to_xml_string(), root.get_assets()


def compile_world(sc: Scenario) -> tuple[mujoco.MjModel, WorldIndex]:
    """Compile the museum of a scenario; returns a fresh model and its name index.

    The MJCF is composed once per configuration (PyMJCF takes about 0.2 s of the 0.2 s) and
    kept; each caller gets its own `MjModel` from it (1-2 ms), so the backend, the renderer
    (which recolours geoms), the viewer and the video checks share the museum but never
    each other's state. A scenario that cannot be hashed (a user's arena holding a list) is
    composed every time."""
    try:
        xml, assets = _mjcf_source(sc)
    except TypeError:  # unhashable
        root = build_mjcf(sc)
        xml, assets = root.to_xml_string(), root.get_assets()
    model = mujoco.MjModel.from_xml_string(xml, assets)
    return model, index_model(model, sc)


def start_poses(sc: Scenario, rng: np.random.Generator) -> np.ndarray:
    """Random non-overlapping start poses (R, 3): x [m], y [m], yaw [rad].

    Robots go to distinct cells of a grid whose cells are a footprint plus `start_clearance`
    wide, with a jitter that keeps them inside their cell, so no two overlap and none touches a
    wall.
    """
    nx, ny, free_cells = start_grid(sc)
    cell = np.array([sc.museum.width / nx, sc.museum.depth / ny])
    radius = max(r.chassis_radius for r in sc.robots)
    cells = free_cells[rng.choice(len(free_cells), size=sc.n_robots, replace=False)]
    jitter = (rng.random((sc.n_robots, 2)) * 2 - 1) * (cell / 2 - radius - sc.start_clearance / 2)
    centre = cell_centres(sc.museum, nx, ny, cells)
    yaw = rng.random(sc.n_robots) * 2 * np.pi - np.pi
    return np.concatenate([centre + jitter, yaw[:, None]], axis=-1)


def check_start_poses(sc: Scenario, poses: np.ndarray) -> None:
    """ConfigError unless explicit start poses (E, R, 3) are finite, inside the museum and
    free of overlaps.

    Inside: every footprint (chassis disc) lies within the walls and clear of the obstacles
    (`museum_mj.sim.arena.free`). Free: no two footprints of an episode overlap (touching is
    allowed).
    MuJoCo would otherwise push overlapping robots apart, or reset a NaN state to the origin,
    and the kinematic twin would carry NaN poses through a whole episode with zero waste.
    """
    try:
        poses = np.asarray(poses, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(
            "robot_poses: must be an array of numbers (x [m], y [m], yaw [rad])"
        ) from None
    if poses.ndim != 3 or poses.shape[1:] != (sc.n_robots, 3):
        raise ConfigError(f"robot_poses: expected shape (E, {sc.n_robots}, 3), got {poses.shape}")
    if not np.isfinite(poses).all():
        e, r, _ = np.argwhere(~np.isfinite(poses))[0]
        raise ConfigError(
            f"robot_poses: episode {e} robot {r} has a non-finite pose {poses[e, r].tolist()}"
        )
    radius = sc.robot_values("chassis_radius")
    outside = ~free(sc.museum, poses[..., :2], radius[None, :])
    if outside.any():
        e, r = np.argwhere(outside)[0]
        raise ConfigError(
            f"robot_poses: episode {e} robot {r} at ({poses[e, r, 0]:g}, {poses[e, r, 1]:g}) m "
            f"is not in the museum's free space (its footprint, {radius[r]:g} m, must lie "
            "inside the walls and clear of every obstacle)"
        )
    gap = np.linalg.norm(poses[:, :, None, :2] - poses[:, None, :, :2], axis=-1)
    reach = radius[:, None] + radius[None, :]
    overlap = np.triu(gap < reach - 1e-12, k=1)
    if overlap.any():
        e, i, j = np.argwhere(overlap)[0]
        raise ConfigError(
            f"robot_poses: episode {e} robots {i} and {j} overlap ({gap[e, i, j]:.4g} m apart, "
            f"footprints need {reach[i, j]:.4g} m)"
        )
