"""The compiled engine's world functions (issue 14) against the NumPy reference, step by step.

The targets' walk (`sim.targets.RandomHeadingWalk`), wander (`control.wander.Wander` with the
controller's strength scaling), the kinematic twin's step (`sim.backends.kinematic.twin_step`)
and the metric sums (`metrics.EpisodeMetrics.record`) run a few hundred steps from the same
states and the same random numbers (drawn from the same episode streams) in both, their state
carried over, and agree after every step; then hand-placed edge cases: targets at a wall and in
a corner, overlapping robots, three in contact, robots on top of each other, exactly touching,
pressed into a wall and a corner, zero and equal wheel speeds, a cover that needs every robot.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("warp", reason="warp-lang is not installed: the compiled engine needs it")

from museum_mj import Scenario  # noqa: E402
from museum_mj.control.wander import Wander  # noqa: E402
from museum_mj.engine import world_arrays as engine  # noqa: E402
from museum_mj.metrics import EpisodeMetrics, minimum_cover_size  # noqa: E402
from museum_mj.sim.backends.kinematic import twin_step  # noqa: E402
from museum_mj.sim.diffdrive import saturate, wheels_to_body  # noqa: E402
from museum_mj.sim.scenario import WanderParams  # noqa: E402
from museum_mj.sim.seeding import BlockNoise, episode_streams  # noqa: E402
from museum_mj.sim.targets import RandomHeadingWalk  # noqa: E402

TOL = 1e-12
CASES = [(name, group) for name in ("1t2r", "3t3r") for group in ("homogeneous", "heterogeneous")]
STEPS = 300
EPISODES = 40


def streams(n: int, kind: str, offset: int = 0) -> list[np.random.Generator]:
    return [getattr(episode_streams(offset + s), kind) for s in range(n)]


def random_wheels(sc: Scenario, shape: tuple[int, ...], seed: int) -> np.ndarray:
    """(*shape, R, 2) wheel speeds, some zero, some equal, a sixth beyond the maximum."""
    rng = np.random.default_rng(seed)
    top = sc.robot_values("max_wheel_speed")[:, None]
    wheels = rng.uniform(-1.0, 1.0, (*shape, sc.n_robots, 2)) * top
    kind = rng.integers(0, 6, (*shape, sc.n_robots))
    wheels[kind == 0] = 0.0
    wheels[kind == 1, 1] = wheels[kind == 1, 0]  # straight: equal wheels
    wheels[kind == 2] = np.broadcast_to(top, wheels.shape)[kind == 2]  # flat out ahead
    wheels[kind == 3] *= 2.5  # to be saturated
    return wheels


def assert_close(got: np.ndarray, want: np.ndarray, what: str) -> None:
    err = np.max(np.abs(got - want), initial=0.0)
    assert err <= TOL, f"{what}: max |error| {err}"


@pytest.mark.parametrize("normal", [False, True], ids=["uniform", "normal"])
def test_pre_drawn_numbers_are_the_block_noise_of_the_reference(normal):
    noise = BlockNoise(streams(3, "wander"), (2, 2), normal=normal)
    want = np.stack([noise.next().copy() for _ in range(2 * engine.BLOCK + 10)], axis=1)
    np.testing.assert_array_equal(engine.pre_draw(streams(3, "wander"), (2, 2), want.shape[1],
                                                  normal=normal), want)  # fmt: skip


def reference_walk(sc: Scenario, start: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """The reference walk from given draws: (E, steps, M, 3) positions and headings."""
    walk = RandomHeadingWalk(sc)
    walk.position = (start[..., :2] * 2 - 1) * walk.bound  # as reset() forms them
    walk.heading = start[..., 2] * 2 * np.pi - np.pi
    walk._noise = SimpleNamespace(next=iter(noise.transpose(1, 0, 2)).__next__)
    return np.stack([np.concatenate([walk.step(), walk.heading[..., None]], -1)
                     for _ in range(noise.shape[1])], axis=1)  # fmt: skip


@pytest.mark.parametrize(("name", "group"), CASES)
def test_target_walk_matches_the_reference_step_by_step(name, group):
    sc = Scenario.preset(name, group)
    walk = RandomHeadingWalk(sc)
    walk.reset(streams(EPISODES, "targets"))
    want = np.stack([np.concatenate([walk.step(), walk.heading[..., None]], -1)
                     for _ in range(STEPS)], axis=1)  # fmt: skip
    start, noise = engine.draw_targets(streams(EPISODES, "targets"), sc.n_targets, STEPS)
    position, heading = engine.target_walk_log(sc, start, noise)
    assert_close(position, want[..., :2], "target positions")
    assert_close(heading, want[..., 2], "target headings")
    turned = heading[:, :-1] + walk.sigma * noise[:, 1:]  # before any mirroring
    ahead = position[:, :-1] + walk.speed * np.stack([np.cos(turned), np.sin(turned)], -1) * walk.dt
    assert (np.abs(ahead) > walk.bound).any(axis=(0, 1, 2)).all()  # mirrored in x and in y


def test_targets_mirror_off_a_wall_and_a_corner():
    sc = Scenario.preset("3t3r")
    near = 1.0 - 1e-4  # a start uniform putting the target just inside the bound
    start = np.array([[[near, 0.5, 0.5], [near, near, 0.625], [0.5, 1 - near, 0.25]]])
    noise = np.zeros((1, 5, 3))  # heading 0 east, pi/4 to the north-east corner, -pi/2 south
    position, heading = engine.target_walk_log(sc, start, noise)
    want = reference_walk(sc, start, noise)
    assert_close(position, want[..., :2], "target positions")
    assert_close(heading, want[..., 2], "target headings")
    assert np.allclose(heading[0, -1], [-np.pi, -0.75 * np.pi, np.pi / 2])  # all reflected


@pytest.mark.parametrize("strength", [None, 1.0], ids=["scenario", "unit"])
@pytest.mark.parametrize(("name", "group"), CASES)
def test_wander_matches_the_reference_step_by_step(name, group, strength):
    sc = Scenario.preset(name, group, **({} if strength is None else
                                         {"wander": WanderParams(strength=strength)}))  # fmt: skip
    assert (sc.wander.strength == 1.0) == (strength == 1.0)
    rng = np.random.default_rng(1)
    seen = rng.random((EPISODES, STEPS, sc.n_robots, sc.n_targets)) < 0.15
    wheels = random_wheels(sc, (EPISODES, STEPS), seed=2)
    r, axle = sc.robot_values("wheel_radius"), sc.robot_values("axle_length")
    wander = Wander(EPISODES, sc.n_robots, sc.wander, streams(EPISODES, "wander"))
    vectors, headings = [], []
    for k in range(STEPS):
        vector = wander.vector(~seen[:, k].any(axis=-1))
        if sc.wander.strength != 1.0:
            vector = vector * sc.wander.strength
        before = wander.heading.copy()
        wander.turned(wheels_to_body(wheels[:, k], r, axle)[1], sc.control_dt)
        vectors.append(vector)
        headings.append(np.stack([before, wander.heading], axis=-1))
    uniforms = engine.draw_wander(streams(EPISODES, "wander"), sc.n_robots, STEPS)
    got_vectors, got_headings = engine.wander_log(sc, uniforms, seen, wheels)
    assert_close(got_vectors, np.stack(vectors, axis=1), "wander vectors")
    assert_close(got_headings, np.stack(headings, axis=1), "wander headings")
    assert 0.0 < (got_vectors == 0.0).all(axis=-1).mean() < 1.0  # searching and tracking


def crowded_poses(sc: Scenario, n: int, seed: int) -> np.ndarray:
    """(n, R, 3) poses: a third crowded around a point (overlaps), a third against the walls."""
    rng = np.random.default_rng(seed)
    limit = sc.half_size - sc.robot_values("chassis_radius")[None, :, None]
    xy = rng.uniform(-1.0, 1.0, (n, sc.n_robots, 2)) * limit
    xy[: n // 3] = xy[: n // 3, :1] * 0.5 + rng.normal(0.0, 0.05, xy[: n // 3].shape)
    walled = slice(n // 3, 2 * n // 3)
    xy[walled] = np.sign(xy[walled]) * (limit - rng.uniform(0.0, 0.1, xy[walled].shape))
    return np.concatenate([xy, rng.uniform(-np.pi, np.pi, (n, sc.n_robots, 1))], axis=-1)


def reference_twin(sc: Scenario, poses: np.ndarray, wheels: np.ndarray) -> np.ndarray:
    """Poses after each step, the wheels saturated as `BatchBackend.set_wheel_speeds` does."""
    out = []
    top = sc.robot_values("max_wheel_speed")
    for k in range(wheels.shape[1]):
        poses = twin_step(poses, saturate(wheels[:, k], top), sc)
        out.append(poses)
    return np.stack(out, axis=1)


@pytest.mark.parametrize(("name", "group"), [*CASES, ("custom", "heterogeneous")])
def test_twin_matches_the_reference_step_by_step(name, group):
    sc = (Scenario.custom(10, 4, group=group) if name == "custom"
          else Scenario.preset(name, group))  # fmt: skip
    poses = crowded_poses(sc, EPISODES, seed=3)
    wheels = random_wheels(sc, (EPISODES, STEPS), seed=4)
    want = reference_twin(sc, poses, wheels)
    assert_close(engine.twin_log(sc, poses, wheels), want, "robot poses")
    limit = sc.half_size - sc.robot_values("chassis_radius")
    assert (np.abs(want[..., :2]) == limit[:, None]).any()  # the clamp acted


def test_twin_edge_cases():
    sc = Scenario.preset("3t3r", "heterogeneous")
    c = sc.robot_values("chassis_radius")
    limit = sc.half_size - c
    wall = [[limit[0] + 0.05, 0.0, 0.0], [0.0, -limit[1], -np.pi / 2], [-1.0, 1.0, 0.0]]
    corner = [[limit[0], limit[0], np.pi / 4], [-limit[1] - 0.1, -limit[1] - 0.1, 0.0],
              [1.0, -1.0, 0.0]]  # fmt: skip
    reach = c[0] + c[1]  # robots 0 and 1 from the origin: their distance is exactly this
    triangle = [[0.0, 0.0, 0.0], [reach, 0.0, 2.0], [reach / 2, 0.1, -1.0]]  # all overlap
    touching = [[0.0, 0.0, 0.0], [reach, 0.0, np.pi], [0.0, c[0] + c[2], 0.5]]
    cases = {
        "overlapping": [[0.0, 0.0, 0.0], [0.05, 0.02, 1.0], [1.0, 1.0, 0.0]],
        "three in contact": triangle,
        "on top of each other": [[0.3, 0.3, 0.0], [0.3, 0.3, 1.0], [0.3, 0.3, -2.0]],
        "exactly touching": touching,
        "pressed into a wall": wall,
        "pressed into a corner": corner,
    }
    poses = np.array(list(cases.values()))
    top = sc.robot_values("max_wheel_speed")
    wheels = np.zeros((len(cases), 6, 3, 2))
    wheels[:, 1] = top[:, None]  # equal wheel speeds: a straight line ahead
    wheels[:, 2] = np.stack([top, top * 0.5], axis=-1)  # an arc
    wheels[:, 3] = np.stack([-top, top], axis=-1)  # a turn on the spot
    wheels[:, 4, :, 0] = np.nextafter(top, 0.0)  # a turn within 1e-9 rad: straight
    wheels[:, 4, :, 1] = top
    want = reference_twin(sc, poses, wheels)
    got = engine.twin_log(sc, poses, wheels)
    for i, what in enumerate(cases):
        assert_close(got[i], want[i], what)
    wrapped = np.remainder(poses[:, :, 2] + np.pi, 2 * np.pi) - np.pi
    np.testing.assert_array_equal(got[:, 0, :, 2], wrapped)  # zero wheels: no turn
    assert np.abs(np.diff(got[:, :2, :, 2], axis=1)).max() == 0.0  # equal wheels: no turn
    np.testing.assert_array_equal(got[3, 0, :, :2], poses[3, :, :2])  # touching: no push
    assert (got[1, 0, :, :2] != poses[1, :, :2]).any(axis=-1).all()  # in contact: all pushed
    assert got[4, 0, 0, 0] == limit[0]  # beyond the wall: clamped back
    assert (got[5, 0, 1, :2] == -limit[1]).all()  # beyond the corner: clamped back
    assert (got[5, 1, 0, :2] == limit[0]).all()  # driven into the corner: held there


def test_twin_keeps_robots_inside_the_bounding_box_of_other_walls():
    sc = Scenario.preset("1t2r")
    c = sc.robot_values("chassis_radius")
    hall = np.array([[-3.0, 1.0, 2.0, 1.0], [2.0, 1.0, 2.0, -0.5], [2.0, -0.5, -3.0, -0.5],
                     [-3.0, -0.5, -3.0, 1.0], [0.0, 0.0, 0.5, 0.5]])  # fmt: skip
    poses = np.array([[[2.5, 1.5, 0.0], [-3.5, -1.0, 0.0]], [[0.0, 0.0, 0.0], [1.0, 0.2, 0.0]]])
    got = engine.twin_log(sc, poses, np.zeros((2, 1, 2, 2)), walls=hall)[:, 0, :, :2]
    np.testing.assert_array_equal(got[0], [[2.0 - c[0], 1.0 - c[0]], [-3.0 + c[1], -0.5 + c[1]]])
    np.testing.assert_array_equal(got[1], poses[1, :, :2])  # inside: left where they are


def reference_metrics(seen: np.ndarray) -> dict[str, np.ndarray]:
    n, steps, n_robots, n_targets = seen.shape
    metrics = EpisodeMetrics(n, n_robots, n_targets, 0.032)
    keys = ("waste_steps", "targets_observed_sum", "free_robots_sum", "unneeded_robots_sum")
    log = {key: [] for key in keys}
    for k in range(steps):
        metrics.record(SimpleNamespace(target_seen=seen[:, k]))
        for key in keys:
            log[key].append(getattr(metrics, key).copy())
    return {key: np.stack(v, axis=1) for key, v in log.items()}


@pytest.mark.parametrize(("n_robots", "n_targets"), [(2, 1), (3, 3), (10, 6)])
def test_metric_sums_match_the_reference_step_by_step(n_robots, n_targets):
    rng = np.random.default_rng(n_robots)
    p = rng.uniform(0.0, 0.5, (EPISODES, 1, 1, 1))
    seen = rng.random((EPISODES, 100 if n_robots == 10 else STEPS, n_robots, n_targets)) < p
    got, want = engine.metrics_log(seen), reference_metrics(seen)
    for key, value in want.items():
        np.testing.assert_array_equal(got[key], value, err_msg=key)
    unneeded = np.diff(want["unneeded_robots_sum"], axis=1, prepend=0.0)
    assert len(np.unique(unneeded)) >= min(n_targets + 1, 4)  # covers of several sizes


@pytest.mark.parametrize("n_robots", [3, 10])
def test_a_cover_that_needs_every_robot(n_robots):
    seen = np.zeros((3, 1, n_robots, n_robots), dtype=bool)
    seen[0, 0] = np.eye(n_robots, dtype=bool)  # each robot alone sees its own target
    seen[1, 0] = np.eye(n_robots, dtype=bool)
    seen[1, 0, 0] = True  # robot 0 sees every target: it alone suffices
    seen[2, 0, :, 0] = True  # all see target 0 only: any one suffices
    got = engine.metrics_log(seen)
    assert minimum_cover_size(seen[:, 0]).tolist() == [n_robots, 1, 1]
    want = reference_metrics(seen)
    for key, value in want.items():
        np.testing.assert_array_equal(got[key], value, err_msg=key)
    assert got["unneeded_robots_sum"][:, 0].tolist() == [0.0, n_robots - 1.0, n_robots - 1.0]
