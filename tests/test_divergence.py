"""Divergence is never a result: the mujoco backend raises `SimulationDiverged` naming the
episode, its seed and the control step, and `python -m museum_mj.run` exits 1 with one line.

Three ways a MuJoCo episode stops being physics, each caught after every control step:
a warning counter rises; qpos/qvel hold a NaN or an infinity; MuJoCo silently reset the
simulation (its time, state and warning counters go back to zero), which only the clock shows.
"""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from museum_mj import Scenario, make_batch
from museum_mj.sim.backends import SimulationDiverged
from museum_mj.sim.backends import mujoco as mujoco_backend

# Inside every documented range (museum_mj.sim.limits), yet unstable at the 16 ms timestep:
# the stiffest velocity servo (10 N m s/rad, 100 N m) on a near-weightless wheel (1e-6 kg m^2
# armature, 0.1 g). MuJoCo flags bad accelerations within a few control steps.
UNSTABLE_TOML = (
    "[robot]\nmotor_gain = 10.0\nmotor_torque_limit = 100.0\nwheel_armature = 1e-6\n"
    "wheel_mass = 1e-4\n"
)


def test_nan_velocity_raises_naming_episode_seed_and_step():
    batch = make_batch(Scenario.preset("1t2r"), "mujoco", seeds=[3, 4])
    batch.set_wheel_speeds(np.full((2, 2, 2), 5.0))
    batch.step()
    batch.step()
    adr = batch.index.root_qvel[1]
    batch._qvel[1, adr] = np.nan  # episode 1, robot 1's free joint
    with pytest.raises(SimulationDiverged) as info:
        batch.step()
    message = str(info.value)
    assert "episode 1 (seed 4) at control step 2" in message, message
    assert "\n" not in message


def test_non_finite_state_is_caught_even_if_mujoco_says_nothing():
    batch = make_batch(Scenario.preset("1t2r"), "mujoco", seeds=[7])

    def robot_0_x(b) -> None:
        b._qpos[0, b.index.root_qpos[0]] = np.inf

    _corrupted(batch, 0, robot_0_x)
    with pytest.raises(SimulationDiverged, match=r"non-finite .* episode 0 \(seed 7\) at control"):
        batch.step()
    assert batch._warnings[..., 0].sum() == 0  # no warning counter would have told


def test_silent_reset_by_mujoco_is_caught(monkeypatch):
    # A 1e4 N m velocity servo, beyond the configuration's ranges, set in a copy of the
    # compiled model: MuJoCo then resets the simulation without raising its warning counters.
    compile_world = mujoco_backend.compile_world

    def unstable(sc: Scenario) -> tuple[mujoco.MjModel, object]:
        model, index = compile_world(sc)
        model = copy.deepcopy(model)  # the compiled model is shared: never change it
        model.actuator_gainprm[:, 0] = 1e4
        model.actuator_biasprm[:, 2] = -1e4
        model.actuator_forcerange[:] = (-1e4, 1e4)
        return model, index

    monkeypatch.setattr(mujoco_backend, "compile_world", unstable)
    batch = make_batch(Scenario.preset("1t2r"), "mujoco", seeds=[0])
    batch.set_wheel_speeds(np.array([[[10.0, -10.0], [10.0, -10.0]]]))
    with pytest.raises(SimulationDiverged) as info:
        for _ in range(300):
            batch.step()
    message = str(info.value)
    assert "episode 0 (seed 0) at control step" in message, message
    assert "MuJoCo reset the simulation" in message, message
    assert batch._warnings[..., 0].sum() == 0  # the warning counters were reset with it


def test_a_healthy_run_passes_every_check():
    batch = make_batch(Scenario.preset("3t3r", group="heterogeneous"), "mujoco", seeds=[1, 2])
    rng = np.random.default_rng(0)
    for k in range(200):
        if k % 20 == 0:
            batch.set_wheel_speeds(rng.uniform(-13, 13, (2, 3, 2)))
        batch.step()
    assert np.isfinite(batch.robot_poses()).all()
    np.testing.assert_allclose(batch._time, 200 * batch.scenario.control_dt, rtol=1e-9)


def _run(tmp_path: Path, config: str, *args: str) -> subprocess.CompletedProcess:
    path = tmp_path / "museum.toml"
    path.write_text(config)
    return subprocess.run(
        [sys.executable, "-m", "museum_mj.run", "--config", str(path), "--out", "out", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )


def _own_lines(stderr: str) -> list[str]:
    """stderr without MuJoCo's own log lines (its warning callback logs through absl)."""
    return [line for line in stderr.splitlines() if not line.startswith("WARNING:absl:")]


def test_run_exits_1_with_one_line_when_the_physics_diverges(tmp_path):
    res = _run(tmp_path, UNSTABLE_TOML, "--backend", "mujoco", "--steps", "200", "--mode", "apf")
    assert res.returncode == 1, (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr
    lines = _own_lines(res.stderr)
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("museum_mj.run: simulation diverged:"), lines
    assert "episode 0 (seed 0) at control step" in lines[0]
    assert not (tmp_path / "out" / "results.jsonl").exists()  # no row for a diverged run


@pytest.mark.parametrize(
    ("config", "field"),
    [
        ("[robot]\nwheel_radius = 1e300\n", "robot.wheel_radius"),
        ("arena_size = 1e300\n", "arena_size"),
        ("n_robots = true\n", "n_robots"),
    ],
)
def test_run_refuses_the_configurations_that_used_to_diverge(tmp_path, config, field):
    res = _run(tmp_path, config, "--backend", "mujoco", "--steps", "200", "--mode", "apf")
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and field in lines[0], res.stderr


def _corrupted(batch, at_step: int, corrupt) -> None:
    """Make MuJoCo's `at_step`-th control step (0-based) end with `corrupt(batch)` applied."""
    step, calls = batch._batch.step, []

    def step_then_corrupt(**kwargs):
        step(**kwargs)
        calls.append(1)
        if len(calls) == at_step + 1:
            corrupt(batch)

    batch._batch.step = step_then_corrupt


def _nan_velocity(batch) -> None:
    batch._qvel[1, batch.index.root_qvel[0]] = np.nan


def _inf_position(batch) -> None:
    batch._qpos[1, batch.index.root_qpos[1] + 1] = np.inf


def _clock_reset(batch) -> None:
    batch._time[1] = 0.0


def _warning(batch) -> None:
    batch._warnings[1, int(mujoco.mjtWarning.mjWARN_BADQACC), 0] += 1


@pytest.mark.parametrize("corrupt", [_nan_velocity, _inf_position, _clock_reset, _warning])
def test_the_compiled_engine_stops_a_failing_episode_as_the_host_checks_do(corrupt):
    """The compiled engine's observe kernel flags the episode (`engine.step.physics_flag`),
    and the host's checks then name it: the reference engine's error, word for word."""
    from museum_mj.episode import run_episodes

    sc, seeds = Scenario.preset("1t2r"), [5, 6, 7]
    messages = {}
    for engine in ("reference", "compiled"):
        batch = make_batch(sc, "mujoco", seeds)
        _corrupted(batch, 3, corrupt)
        with pytest.raises(SimulationDiverged) as info:
            run_episodes(sc, "apf", batch, seeds, 10, engine=engine)
        messages[engine] = str(info.value)
    assert messages["compiled"] == messages["reference"]
    assert "episode 1 (seed 6) at control step 3," in messages["compiled"]


def test_the_compiled_engine_leaves_a_healthy_batch_to_its_kernel(monkeypatch):
    """No host check runs while no episode is flagged: the kernel's pass is the check."""
    from museum_mj.episode import run_episodes

    sc, seeds = Scenario.preset("3t3r", group="heterogeneous"), [1, 2]
    batch = make_batch(sc, "mujoco", seeds)
    host = []
    monkeypatch.setattr(batch, "_check_state", lambda: host.append("state"))
    monkeypatch.setattr(batch, "_check_warnings", lambda: host.append("warnings"))
    run_episodes(sc, "learning", batch, seeds, 60, engine="compiled")
    assert host == []
    run_episodes(sc, "learning", batch, seeds, 2, engine="reference")
    assert host == ["warnings", "state"] * 2  # the reference engine's path checks on the host
