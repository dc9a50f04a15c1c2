"""Museums beyond the paper's square (`museum_mj.sim.arena`): their geometry, the view
obstacles block, robots and targets that stay out of walls and obstacles on both backends,
the compiled engine equal to the reference in every museum, and a user's museum in one file."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from museum_mj.episode import StepView, run_episodes
from museum_mj.lab.grid import fingerprint, resolved
from museum_mj.sim import arena as ar
from museum_mj.sim.scenario import ConfigError, Scenario, apply_overrides
from museum_mj.sim.sensing import sense

ROOT = Path(__file__).resolve().parents[1]
MUSEUMS = ("rectangle", "gallery", "hall")


def museum(kind: str, preset: str = "3t3r", group: str = "homogeneous") -> Scenario:
    return apply_overrides({"arena": {"kind": kind}}, preset, group)


def test_the_paper_square_keeps_its_fingerprints():
    """Rows made before museums had a floor plan still name the same configurations."""
    manifest = json.loads((ROOT / "experiments/results/paper/configs.json").read_text())
    for fp, entry in manifest.items():
        sc = replace(Scenario.preset(entry["scenario"], entry["group"]), steps=entry["steps"])
        assert fingerprint(sc) == fp
        assert "arena" not in resolved(sc)
    other = museum("gallery")
    assert resolved(other)["arena"]["kind"] == "gallery"
    assert fingerprint(other) != fingerprint(Scenario.preset("3t3r"))


@pytest.mark.parametrize("kind", ["square", *MUSEUMS])
def test_walls_and_obstacles_lie_inside_and_the_faces_are_closed(kind):
    a = ar.ARENAS[kind]()
    segments = ar.wall_segments(a)
    hx, hy = a.half
    assert segments.shape == (4 + 4 * len(ar.obstacle_array(a)), 4)
    assert (np.abs(segments[:, [0, 2]]) <= hx + 1e-12).all()
    assert (np.abs(segments[:, [1, 3]]) <= hy + 1e-12).all()
    edges = segments[4:].reshape(-1, 4, 4)  # each obstacle's four edges close into a loop
    np.testing.assert_allclose(edges[:, :, 2:], np.roll(edges[:, :, :2], -1, axis=1))


def _depth(frames: np.ndarray, a: np.ndarray, b: np.ndarray, n: int = 2001) -> np.ndarray:
    """The deepest any of n points along each segment lies inside an obstacle, m (negative:
    how far the segment stays outside): > 0 is the brute-force ray test's "blocked"."""
    t = np.linspace(0.0, 1.0, n)
    points = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
    lx, ly = ar._local(frames, points[..., 0], points[..., 1])
    inside = np.minimum(frames[:, 2] - np.abs(lx), frames[:, 3] - np.abs(ly))
    return inside.max(axis=(1, 2))


@pytest.mark.parametrize("seed", range(3))
def test_occlusion_is_exact_against_a_brute_force_ray_test(seed):
    rng = np.random.default_rng(seed)
    boxes = np.column_stack([rng.uniform(-1.5, 1.5, (6, 2)), rng.uniform(0.05, 0.5, (6, 2)),
                             rng.uniform(-np.pi, np.pi, 6)])  # fmt: skip

    class Tilted(ar.SquareRoom):
        def obstacles(self) -> np.ndarray:
            return boxes

    frames = ar.obstacle_frames(Tilted())
    a, b = rng.uniform(-2, 2, (1000, 2)), rng.uniform(-2, 2, (1000, 2))
    got = ar.blocked_by(frames, a, b)
    depth = _depth(frames, a, b)
    differ = got != (depth > 0)
    assert 0.2 < got.mean() < 0.8  # both outcomes are exercised
    assert differ.mean() < 0.01  # the sampler misses only segments that graze a corner:
    assert (np.abs(depth[differ]) < 4e-3).all()  # within a sample spacing (< 3 mm) of it
    np.testing.assert_array_equal(got, ar.blocked_by(frames, b, a))  # the view is mutual


def test_an_obstacle_hides_a_target_and_a_robot_within_range():
    sc = apply_overrides({"arena": {"kind": "hall", "case_length": 0.3}}, "1t2r", "homogeneous")
    cx, cy, hx, hy, _ = ar.obstacle_array(sc.museum)[5]  # the northern display case
    assert (cx, cy, hx, hy) == (0.0, 1.5, 0.15, 0.2)
    poses = np.array([[[-0.2, 1.5, 0.0], [0.22, 1.62, 0.0]]])  # either side of the case
    target = np.array([[[0.25, 1.5]]])  # 0.45 m from robot 0, behind the case
    r = sense(poses, target, sc)
    assert not r.target_seen[0, 0, 0] and r.target_seen[0, 1, 0]
    assert not r.robot_seen[0, 0, 1] and not r.robot_seen[0, 1, 0]  # 0.44 m apart, hidden
    assert (r.target_xy[0, 0, 0] == 0).all() and (r.robot_xy[0, 0, 1] == 0).all()
    square = sense(poses, target, Scenario.preset("1t2r"))
    assert square.target_seen[0, 0, 0] and square.robot_seen[0, 0, 1]


def _gap(frames: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(..., P) distance of each point (..., 2) to each obstacle (0 inside), m."""
    lx, ly = ar._local(frames, xy[..., 0], xy[..., 1])
    return np.hypot(
        np.maximum(np.abs(lx) - frames[:, 2], 0), np.maximum(np.abs(ly) - frames[:, 3], 0)
    )


@pytest.mark.parametrize("kind", MUSEUMS)
@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_nothing_is_ever_inside_a_wall_or_an_obstacle_over_60_s(kind, backend):
    """60 s of random wheel commands (changed every second): every robot and target stays
    in the museum's free space, and robots do run into the obstacles."""
    from museum_mj.sim.backends import make_batch

    sc = museum(kind, "3t3r", "heterogeneous")
    sim = make_batch(sc, backend, [0, 1])
    rng = np.random.default_rng(0)
    top = sc.robot_values("max_wheel_speed")[None, :, None]
    radius = sc.robot_values("chassis_radius")
    frames = ar.obstacle_frames(sc.museum)
    closest = np.inf
    for t in range(int(60 / sc.control_dt)):
        if t % 31 == 0:  # mostly forward, turning
            wheels = rng.uniform(0.2, 1.0, (2, sc.n_robots, 2)) * top
        sim.set_wheel_speeds(wheels)
        sim.step()
        targets = sim.target_positions()
        xy = sim.robot_poses()[..., :2]
        assert ar.free(sc.museum, xy, radius - 0.02).all(), t  # contact slack on MuJoCo
        assert ar.free(sc.museum, targets, sc.targets.radius - 1e-9).all(), t
        hx, hy = sc.museum.half
        walls = np.minimum(hx - np.abs(xy[..., 0]), hy - np.abs(xy[..., 1]))[..., None]
        gaps = np.concatenate([walls, _gap(frames, xy)], axis=-1) - radius[None, :, None]
        closest = min(closest, float(gaps.min()))
    assert closest < 0.01  # they did run into walls or obstacles


def test_mujoco_robots_collide_with_an_obstacle():
    """Driven straight at a pillar, a MuJoCo robot stops against it."""
    from museum_mj.sim.backends import make_batch

    sc = museum("hall", "1t2r")
    cx, cy, p, _, _ = ar.obstacle_array(sc.museum)[0]
    sim = make_batch(sc, "mujoco", [0])
    start = np.array([[[cx - p - 0.5, cy, 0.0], [cx - p - 0.5, cy + 1.0, 0.0]]])
    sim.reset([0], robot_poses=start)
    closest = np.inf
    for _ in range(200):
        sim.set_wheel_speeds(np.full((1, 2, 2), 8.0))
        sim.step()
        closest = min(closest, cx - p - sim.robot_poses()[0, 0, 0])
    radius = sc.robots[0].chassis_radius
    assert radius - 0.02 < closest < radius + 0.05  # it reached the pillar and stayed out


@pytest.mark.parametrize("kind", MUSEUMS)
@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_the_compiled_engine_equals_the_reference_in_every_museum(kind, backend):
    sc = museum(kind, "3t3r", "heterogeneous")
    steps = 600 if backend == "kinematic" else 200
    views: dict[str, list[StepView]] = {"reference": [], "compiled": []}
    results = {
        e: run_episodes(sc, "learning", backend, [3, 4], steps, on_step=views[e].append, engine=e)
        for e in views
    }
    for a, b in zip(views["reference"], views["compiled"], strict=True):
        np.testing.assert_array_equal(a.robot_poses, b.robot_poses)
        np.testing.assert_array_equal(a.target_positions, b.target_positions)
        np.testing.assert_array_equal(a.observers, b.observers)
    for a, b in zip(*results.values(), strict=True):
        assert {**a.summary(), "engine": ""} == {**b.summary(), "engine": ""}


def test_the_museums_exercise_what_they_add():
    """In a gallery run obstacles matter: targets in range are hidden behind walls, and
    targets run into walls and are turned back."""
    sc = museum("gallery", "3t3r")
    seen: list[StepView] = []
    run_episodes(sc, "apf", "kinematic", list(range(8)), 5000, on_step=seen.append)
    poses = np.stack([v.robot_poses for v in seen])
    targets = np.stack([v.target_positions for v in seen])
    frames = ar.obstacle_frames(sc.museum)
    hidden = ar.blocked_by(frames, poses[:, :, :, None, :2], targets[:, :, None, :, :])
    near = np.hypot(*(poses[:, :, :, None, :2] - targets[:, :, None]).transpose(4, 0, 1, 2, 3))
    assert (hidden & (near <= sc.sensing_range)).any()  # a target in range, behind a wall
    step = sc.targets.speed * sc.control_dt
    assert (_gap(frames, targets) < sc.targets.radius + step).any()  # a target met a wall


@pytest.mark.parametrize("kind", ["gallery", "hall"])
def test_the_compiled_twin_pushes_robots_out_as_the_reference(kind):
    from museum_mj.engine.world_arrays import twin_log
    from museum_mj.sim.backends.kinematic import twin_step
    from museum_mj.sim.seeding import episode_streams
    from museum_mj.sim.world import start_poses

    sc = museum(kind, "3t3r")
    rng = np.random.default_rng(1)
    poses = np.stack([start_poses(sc, episode_streams(s).start) for s in range(6)])
    wheels = np.repeat(rng.uniform(-10, 10, (6, 40, 3, 2)), 25, axis=1)  # 1000 steps
    got = twin_log(sc, poses, wheels)
    want, p = [], poses
    for k in range(wheels.shape[1]):
        p = twin_step(p, wheels[:, k], sc)
        want.append(p)
    np.testing.assert_array_equal(got, np.stack(want, axis=1))
    radius = sc.robots[0].chassis_radius
    touching = np.isclose(_gap(ar.obstacle_frames(sc.museum), got[..., :2]), radius, atol=1e-9)
    assert touching.any()  # pushed out of an obstacle, onto its surface


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"kind": "castle"}, "unknown museum"),
        ({"kind": "gallery", "doors": 2}, "arena.doors: unknown key"),
        ({"kind": "gallery", "width": -1}, "arena.width"),
        ({"kind": "rectangle", "width": 500.0}, "arena.width"),
        ({"kind": "gallery", "door": "wide"}, "arena.door: must be a number"),
        ({"kind": "nowhere.module:Room"}, "cannot load"),
        ({"kind": "museum_mj.sim.scenario:Scenario"}, "not a dataclass subclassing"),
        ("gallery", "expected a table"),
    ],
)
def test_bad_museums_are_refused_in_one_line(table, message):
    with pytest.raises(ConfigError, match=message) as err:
        apply_overrides({"arena": table}, "1t2r", "homogeneous")
    assert "\n" not in str(err.value)


USER_MUSEUM = '''
from dataclasses import dataclass

import numpy as np

from museum_mj.sim.arena import Arena


@dataclass(frozen=True)
class OnePillar(Arena):
    """A 5 m x 4 m room with one square pillar of `pillar` m in its middle."""

    width: float = 5.0
    depth: float = 4.0
    pillar: float = 0.6

    def obstacles(self) -> np.ndarray:
        return np.array([[0.0, 0.0, self.pillar / 2, self.pillar / 2, 0.0]])
'''


def test_a_users_museum_in_one_file_runs_through_config(tmp_path):
    (tmp_path / "my_museum.py").write_text(USER_MUSEUM)
    config = tmp_path / "museum.toml"
    config.write_text('[arena]\nkind = "my_museum:OnePillar"\npillar = 0.8\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "museum_mj.run", "--mode", "apf", "--backend", "kinematic",
           "--steps", "300", "--config", str(config), "--out", str(out)]  # fmt: skip
    env = {"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin", "MUJOCO_GL": "egl"}
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    sys.path.insert(0, str(tmp_path))
    try:
        sc = apply_overrides({"arena": {"kind": "my_museum:OnePillar", "pillar": 0.8}},
                             "1t2r", "homogeneous")  # fmt: skip
    finally:
        sys.path.remove(str(tmp_path))
    assert ar.arena_kind(sc.museum) == "my_museum:OnePillar"
    assert resolved(sc)["arena"] == {"kind": "my_museum:OnePillar", "width": 5.0, "depth": 4.0,
                                     "pillar": 0.8}  # fmt: skip
    assert sc.museum.width == 5.0 and len(ar.wall_segments(sc.museum)) == 8


def test_the_museums_run_through_the_sweep_on_both_backends(tmp_path):
    from museum_mj.lab.sweep import main

    variants = "".join(f'[variants.{k}]\narena = {{ kind = "{k}" }}\n' for k in MUSEUMS)
    grid = tmp_path / "museums.toml"
    grid.write_text(
        'name = "museums"\nscenarios = ["3t3r"]\ngroups = ["homogeneous"]\nmodes = ["learning"]\n'
        'backends = ["kinematic", "mujoco"]\nepisodes = 1\nsteps = 40\n' + variants
    )
    assert main([str(grid), "--out", str(tmp_path / "out"), "--no-report"]) == 0
    rows = [json.loads(line) for line in (tmp_path / "out/results.jsonl").read_text().splitlines()]
    assert sorted((r["variant"], r["backend"]) for r in rows) == sorted(
        (k, b) for k in MUSEUMS for b in ("kinematic", "mujoco")
    )


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_the_museums_run_through_the_env(backend):
    from museum_mj.env import MuseumParallelEnv

    env = MuseumParallelEnv(config={"arena": {"kind": "gallery"}}, scenario="3t3r",
                            backend=backend, max_cycles=30)  # fmt: skip
    obs, _ = env.reset(seed=0)
    n_walls = len(ar.wall_segments(env.scenario.museum))
    assert env.n_slots == 3 + 2 + n_walls == 33
    assert all(o.shape == (3 * env.n_slots,) for o in obs.values())
    for _ in range(30):
        obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert env.state().shape == env.state_space.shape
    env.close()


def test_run_video_films_a_museum(tmp_path):
    from museum_mj.run import main

    video = tmp_path / "hall.mp4"
    code = main(["--config", str(ROOT / "experiments/museums/hall.toml"), "--scenario", "3t3r",
                 "--backend", "kinematic", "--steps", "60", "--video", str(video),
                 "--out", str(tmp_path), "--width", "320", "--height", "240"])  # fmt: skip
    assert code == 0 and video.stat().st_size > 1000


def test_run_video_composes_the_museum_once(tmp_path, monkeypatch):
    """The backend, the renderer and the video checks share one composition of the MJCF."""
    from museum_mj.run import main
    from museum_mj.sim import world

    calls = []
    real = world.build_mjcf
    monkeypatch.setattr(world, "build_mjcf", lambda sc: calls.append(sc) or real(sc))
    world._mjcf_source.cache_clear()
    code = main(["--config", str(ROOT / "experiments/museums/gallery.toml"), "--backend",
                 "mujoco", "--steps", "30", "--video", str(tmp_path / "g.mp4"),
                 "--out", str(tmp_path), "--width", "160", "--height", "120"])  # fmt: skip
    assert code == 0 and len(calls) == 1
