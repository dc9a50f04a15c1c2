"""Configurations and start poses are checked before anything is built.

Every physical parameter has a documented range (`museum_mj.sim.limits.PHYSICAL_RANGES`), a
batch's arrays are estimated and bounded before allocation, and explicit start poses must be
finite, inside the museum and free of overlaps, on either backend.
"""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from museum_mj import Scenario, make_backend
from museum_mj.episode import run_episodes
from museum_mj.sim.limits import MAX_SUBSTEPS, PHYSICAL_RANGES, check_memory
from museum_mj.sim.params import RobotSpec
from museum_mj.sim.scenario import ConfigError, apply_overrides

ROOT = Path(__file__).parent.parent


def _with(name: str, value: float) -> Scenario:
    """The default 1t2r museum with one parameter (of every robot) set to `value`."""
    section, _, field = name.rpartition(".")
    if section == "robot":
        return Scenario.custom(2, 1, robot=RobotSpec(**{field: value}))
    if section:
        sub = dataclasses.replace(getattr(Scenario(), section), **{field: value})
        return Scenario(**{section: sub})
    return Scenario(**{field: value})


@pytest.mark.parametrize("name", sorted(PHYSICAL_RANGES))
def test_each_physical_parameter_is_refused_outside_its_range(name: str) -> None:
    r = PHYSICAL_RANGES[name]
    for value in (r.high * 10 + 1, r.low / 10 if r.low > 0 else -1.0):
        with pytest.raises(ConfigError, match=f"^{re.escape(name)}"):
            _with(name, value)


def test_the_presets_lie_inside_every_range() -> None:
    for preset in ("1t2r", "3t3r"):
        for group in ("homogeneous", "heterogeneous"):
            Scenario.preset(preset, group=group)  # raises if outside


def test_tiny_physics_steps_are_refused_before_anything_is_built() -> None:
    with pytest.raises(ConfigError, match="^physics_dt: 1e-09 s is outside"):
        Scenario(physics_dt=1e-9)
    too_many = f"physics steps per control step.*at most {MAX_SUBSTEPS}"
    with pytest.raises(ConfigError, match=too_many):
        Scenario(control_dt=0.5, physics_dt=1e-4)


def test_huge_target_counts_are_refused_by_their_bound_and_memory_estimate() -> None:
    with pytest.raises(ConfigError, match="^n_targets: at most 32 targets"):
        Scenario.custom(2, 10_000_000)
    with pytest.raises(ConfigError, match="^n_targets: a batch of 10000000 episode"):
        check_memory(Scenario.custom(2, 32), 10_000_000)


def test_a_learner_table_too_big_for_a_batch_is_refused_before_allocation() -> None:
    sc = apply_overrides({"learning": {"max_count": 1000}}, "1t2r", "homogeneous")
    run_episodes(sc, "apf", "kinematic", list(range(100)), steps=1)  # no table: fine
    with pytest.raises(ConfigError, match="^learning.max_count: a batch of 100 episode"):
        run_episodes(sc, "learning", "kinematic", list(range(100)), steps=1)


def test_sweep_refuses_an_oversized_table_up_front(tmp_path: Path) -> None:
    (tmp_path / "big.toml").write_text("[learning]\nmax_count = 1000\n")
    out = tmp_path / "out"
    res = subprocess.run(
        [sys.executable, "-m", "museum_mj.sweep", str(ROOT / "experiments" / "smoke.toml"),
         "--modes", "learning", "--backend", "kinematic", "--episodes", "100", "--steps", "5",
         "--config", str(tmp_path / "big.toml"), "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "learning.max_count: a batch of 100" in res.stderr
    assert not (out / "results.jsonl").exists()


def _poses(*xyz: tuple[float, float, float]) -> np.ndarray:
    return np.array(xyz, dtype=float)


BAD_POSES = {
    "non-finite": (_poses((np.nan, 0, 0), (1, 1, 0)), "robot 0 has a non-finite pose"),
    "outside": (
        _poses((0, 0, 0), (1.97, 0, 0)),
        "robot 1 at (1.97, 0) m is not in the museum's free space",
    ),
    "overlapping": (_poses((0, 0, 0), (0.1, 0, 0)), "robots 0 and 1 overlap (0.1 m apart"),
    "strings": (np.array([["a", "b", "c"]] * 2), "must be an array of numbers"),
    "shape": (_poses((0, 0, 0)), "expected shape"),
}


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
@pytest.mark.parametrize("case", sorted(BAD_POSES))
def test_bad_start_poses_are_refused(backend: str, case: str) -> None:
    sim = make_backend(Scenario.preset("1t2r"), backend=backend, seed=0)
    poses, said = BAD_POSES[case]
    with pytest.raises(ConfigError, match="^robot_poses: .*" + re.escape(said)):
        sim.reset(seed=1, robot_poses=poses)


def test_good_start_poses_are_taken_as_given() -> None:
    poses = _poses((-1.0, 0.5, 0.3), (1.935, -1.935, -2.0))  # touching two walls is inside
    for backend in ("kinematic", "mujoco"):
        sim = make_backend(Scenario.preset("1t2r"), backend=backend, seed=0)
        sim.reset(seed=1, robot_poses=poses)
        np.testing.assert_allclose(sim.robot_poses(), poses, atol=1e-6)


def test_a_refused_reset_changes_nothing() -> None:
    sim = make_backend(Scenario.preset("1t2r"), backend="kinematic", seed=3)
    for _ in range(5):
        sim.step()
    before = (sim.batch.seeds, sim.robot_poses(), sim.time)
    with pytest.raises(ConfigError):
        sim.reset(seed=8, robot_poses=BAD_POSES["overlapping"][0])
    assert sim.batch.seeds == before[0] and sim.time == before[2]
    np.testing.assert_array_equal(sim.robot_poses(), before[1])
