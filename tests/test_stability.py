"""Long runs under random wheel commands stay physical: no divergence, no MuJoCo warning, no
robot through a wall or on its side, no target out of the museum.

Each preset runs as one batch of several seeded episodes for 60 s of simulated time.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import GROUP_NAMES, PRESET_NAMES

from museum_mj import Scenario, make_batch

SIM_SECONDS = 60.0
COMMAND_EVERY = 20  # control steps between new random wheel commands
WALL_TOLERANCE = 0.005  # m of contact penetration allowed past a wall face
# m of chassis-chassis interpenetration allowed: two soft contacts closing at up to 0.69 m/s
# (at physics_dt 16 ms MuJoCo's contact time constant is at least 2 physics steps)
OVERLAP_TOLERANCE = 0.01
MAX_TILT = 0.2  # rad
SEEDS = [11, 12, 13, 14]


def _random_run(sc: Scenario, backend: str, steps: int, seeds: list[int]) -> dict[str, float]:
    """Drive a batch with random wheel commands, checking the invariants after every step.

    Returns the worst values seen (for the assertion messages).
    """
    batch = make_batch(sc, backend, seeds=seeds)
    rng = np.random.default_rng(seeds[0])
    limit_xy = sc.half_size - batch.chassis_radius[None, :, None] + WALL_TOLERANCE
    target_bound = sc.half_size - sc.targets.radius + 1e-9
    worst = {"wall_excess": -np.inf, "tilt": 0.0, "target_excess": -np.inf, "overlap": 0.0}
    reach = batch.chassis_radius[:, None] + batch.chassis_radius[None, :]
    pairs = ~np.eye(sc.n_robots, dtype=bool)
    path = np.zeros((len(seeds), sc.n_robots))
    previous = batch.robot_poses()[..., :2]
    for k in range(steps):
        if k % COMMAND_EVERY == 0:
            unit = rng.uniform(-1.0, 1.0, size=(len(seeds), sc.n_robots, 2))
            batch.set_wheel_speeds(unit * batch.max_wheel_speed[None, :, None])
        batch.step()  # raises SimulationDiverged on any MuJoCo warning or error
        poses = batch.robot_poses()
        assert np.all(np.isfinite(poses)), f"non-finite pose at step {k}"
        excess = np.abs(poses[..., :2]) - limit_xy
        worst["wall_excess"] = max(worst["wall_excess"], float(excess.max()))
        assert np.all(excess <= 0), f"robot beyond a wall at step {k}: {poses}"
        tilt = batch.robot_tilt()
        worst["tilt"] = max(worst["tilt"], float(tilt.max()))
        assert np.all(tilt < MAX_TILT), f"robot tipped at step {k}: tilt {tilt}"
        targets = batch.target_positions()
        t_excess = np.abs(targets).max() - target_bound
        worst["target_excess"] = max(worst["target_excess"], float(t_excess))
        assert t_excess <= 0, f"target out of the museum at step {k}: {targets}"
        if backend == "mujoco" and sc.n_robots > 1:
            # Chassis are solid: they touch but do not pass through each other.
            gap = np.linalg.norm(poses[:, :, None, :2] - poses[:, None, :, :2], axis=-1) - reach
            overlap = float(-gap[:, pairs].min())
            worst["overlap"] = max(worst["overlap"], overlap)
            assert overlap <= OVERLAP_TOLERANCE, f"robots interpenetrate at step {k}: {overlap} m"
        path += np.linalg.norm(poses[..., :2] - previous, axis=-1)
        previous = poses[..., :2]
    # The run exercised the robots: every one of them travelled.
    assert np.all(path > 0.3), f"robots hardly moved: path lengths {path} m"
    if backend == "mujoco":
        assert batch._warnings[..., 0].sum() == 0
    return worst


@pytest.mark.slow
@pytest.mark.parametrize("group", GROUP_NAMES)
@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_mujoco_stable_under_random_commands(preset, group):
    sc = Scenario.preset(preset, group=group)
    steps = round(SIM_SECONDS / sc.control_dt)
    assert steps == 1875
    worst = _random_run(sc, "mujoco", steps, SEEDS)
    print(f"{preset} {group}: worst {worst}")


@pytest.mark.parametrize("group", GROUP_NAMES)
@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_kinematic_stays_inside_under_random_commands(preset, group):
    sc = Scenario.preset(preset, group=group)
    _random_run(sc, "kinematic", 500, SEEDS)


def test_crowded_mujoco_museum_is_stable():
    """Eight robots and eight targets for 10 s: many robot-robot and wall contacts."""
    sc = Scenario.custom(8, 8)
    _random_run(sc, "mujoco", round(10.0 / sc.control_dt), [5, 6])
