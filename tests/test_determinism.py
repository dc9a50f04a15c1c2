"""Seeding: one integer seed fixes an episode bit for bit, on either backend."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BACKEND_NAMES

from museum_mj import Scenario, make_backend, make_batch

STEPS = 200


def _commands(sc: Scenario, seed: int, steps: int) -> np.ndarray:
    """(steps, R, 2) wheel commands derived from the seed, new ones every 10 steps."""
    rng = np.random.default_rng([seed, 12345])
    limits = np.array([r.max_wheel_speed for r in sc.robots])
    blocks = rng.uniform(-1.2, 1.2, size=(steps // 10 + 1, sc.n_robots, 2)) * limits[:, None]
    return np.repeat(blocks, 10, axis=0)[:steps]


def _run(sc: Scenario, backend: str, seed: int, steps: int = STEPS):
    """A fresh backend: (steps + 1, R, 3) poses and (steps + 1, M, 2) target positions."""
    sim = make_backend(sc, backend=backend, seed=seed)
    commands = _commands(sc, seed, steps)
    poses, targets = [sim.robot_poses()], [sim.target_positions()]
    for k in range(steps):
        sim.set_wheel_speeds(commands[k])
        sim.step()
        poses.append(sim.robot_poses())
        targets.append(sim.target_positions())
    return np.array(poses), np.array(targets)


@pytest.mark.parametrize("backend", BACKEND_NAMES)
@pytest.mark.parametrize("preset", ["1t2r", "3t3r"])
def test_same_seed_is_bit_identical(backend, preset):
    sc = Scenario.preset(preset, group="heterogeneous")
    poses_a, targets_a = _run(sc, backend, seed=7)
    poses_b, targets_b = _run(sc, backend, seed=7)
    np.testing.assert_array_equal(poses_a, poses_b)
    np.testing.assert_array_equal(targets_a, targets_b)
    # The run did something: robots and targets moved.
    assert np.abs(poses_a[-1, :, :2] - poses_a[0, :, :2]).max() > 0.05
    assert np.abs(targets_a[-1] - targets_a[0]).max() > 0.05


@pytest.mark.parametrize("backend", BACKEND_NAMES)
def test_reset_with_the_same_seed_repeats_the_episode(backend):
    """Resetting one backend (rather than building a new one) replays the episode exactly."""
    sc = Scenario.preset("3t3r")
    sim = make_backend(sc, backend=backend, seed=3)
    commands = _commands(sc, 3, 60)
    runs = []
    for _ in range(2):
        sim.reset(seed=3)
        trace = []
        for k in range(60):
            sim.set_wheel_speeds(commands[k])
            sim.step()
            trace.append(
                np.concatenate([sim.robot_poses().ravel(), sim.target_positions().ravel()])
            )
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize("backend", BACKEND_NAMES)
def test_different_seeds_give_different_starts(backend):
    sc = Scenario.preset("3t3r")
    sim = make_backend(sc, backend=backend, seed=0)
    starts = []
    for seed in range(20):
        sim.reset(seed=seed)
        starts.append((sim.robot_poses(), sim.target_positions()))
    for a in range(len(starts)):
        for b in range(a + 1, len(starts)):
            assert not np.allclose(starts[a][0], starts[b][0]), (a, b)
            assert not np.allclose(starts[a][1], starts[b][1]), (a, b)


def test_target_trajectories_identical_on_both_backends():
    """The targets' motion depends on the seed only, not on the backend or the robots."""
    sc = Scenario.preset("3t3r")
    _, targets_mj = _run(sc, "mujoco", seed=21)
    _, targets_kin = _run(sc, "kinematic", seed=21)
    assert np.array_equal(targets_mj, targets_kin)
    # Also the start poses the seed draws are the same on both backends.
    start_mj = make_backend(sc, backend="mujoco", seed=21).robot_poses()
    start_kin = make_backend(sc, backend="kinematic", seed=21).robot_poses()
    np.testing.assert_allclose(start_mj, start_kin, atol=1e-12)


@pytest.mark.parametrize("backend", BACKEND_NAMES)
def test_episode_alone_equals_episode_in_a_batch(backend):
    """Episode e sees the same numbers (and physics) alone or in a batch with others."""
    sc = Scenario.preset("1t2r", group="heterogeneous")
    seeds = [4, 9, 2]
    steps = 80
    batch = make_batch(sc, backend, seeds=seeds)
    commands = np.stack([_commands(sc, s, steps) for s in seeds], axis=1)  # (T, E, R, 2)
    for k in range(steps):
        batch.set_wheel_speeds(commands[k])
        batch.step()
    for e, seed in enumerate(seeds):
        poses, targets = _run(sc, backend, seed, steps)
        np.testing.assert_array_equal(batch.target_positions()[e], targets[-1])
        np.testing.assert_array_equal(batch.robot_poses()[e], poses[-1])
