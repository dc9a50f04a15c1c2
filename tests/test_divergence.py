"""Divergence is never a result: the mujoco backend raises `SimulationDiverged` naming the
episode, its seed and the control step, and `python -m museum_mj.run` exits 1 with one line.

Three ways a MuJoCo episode stops being physics, each caught after every control step:
a warning counter rises (MuJoCo resets an unstable simulation and counts the warning);
qpos/qvel hold a NaN or an infinity; the simulation was reset without a warning, which only
the clock shows.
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
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.backends.mujoco_checks import warning_counts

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

    def robot_0_x(arrays, row, index) -> None:
        arrays["qpos"][row, index.root_qpos[0]] = np.inf

    _corrupted(batch, 0, robot_0_x, episode=0)
    with pytest.raises(SimulationDiverged, match=r"non-finite .* episode 0 \(seed 7\) at control"):
        batch.step()
    assert warning_counts(batch._warnings).sum() == 0  # no warning counter would have told


def test_the_checks_count_warnings_not_their_info():
    """A warning on DOF 0 (its info 0, as at reset) is a rise: the checks read how many times
    MuJoCo raised each warning, not the last one's info, which was 0 before."""
    batch = make_batch(Scenario.preset("1t2r"), "mujoco", seeds=[3])
    assert batch.index.root_qvel[0] == 0  # robot 0's free joint holds DOF 0
    batch._qvel[0, 0] = np.nan
    batch.step_physics()
    bound, kind = batch.bound_arrays(), int(mujoco.mjtWarning.mjWARN_BADQVEL)
    assert batch._warnings[0, kind, 0] == 0  # the info of the last warning: DOF 0
    assert bound["warnings"][0, kind] == bound["warnings_seen"][0, kind] + 1


def test_mujoco_resetting_an_unstable_simulation_is_caught_by_its_warning(monkeypatch):
    # A 1e4 N m velocity servo, beyond the configuration's ranges, set in a copy of the
    # compiled model: MuJoCo resets the simulation and counts mjWARN_BADQACC, whose info is
    # 0 (so a check that read the info, not the count, saw only the clock go back).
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
    assert message.startswith("mjWARN_BADQACC in episode 0"), message
    kind = int(mujoco.mjtWarning.mjWARN_BADQACC)
    assert warning_counts(batch._warnings)[0, kind] == 1
    assert batch._warnings[0, kind, 0] == 0  # its info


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


def _corrupted(batch, at_step: int, corrupt, episode: int = 1) -> None:
    """Make MuJoCo's `at_step`-th control step (0-based) end with `corrupt(arrays, row,
    index)` applied to the episode's row of the batch's bound arrays."""
    step, calls = batch._batch.step, []

    def step_then_corrupt(**kwargs):
        step(**kwargs)
        calls.append(1)
        if len(calls) == at_step + 1:
            corrupt(batch.bound_arrays(), episode, batch.index)

    batch._batch.step = step_then_corrupt


def _lanes_physics(monkeypatch, make_step) -> None:
    """Every lane's kernel steps its physics through make_step(lane, mjb_step), a Python
    function of mjb_step's arguments (`Lane.step_through`)."""
    from museum_mj.sim.backends import mujoco_cbatch
    from museum_mj.sim.backends.mujoco_lanes import Lane

    mjb_step = mujoco_cbatch.STEP_FUNCTION(mujoco_cbatch.MJB_STEP)
    make = Lane.__init__

    def through(lane: Lane, *args) -> None:
        make(lane, *args)
        lane.step_through(make_step(lane, mjb_step))

    monkeypatch.setattr(Lane, "__init__", through)


def _control_step(lane) -> int:
    """The control step a lane's next physics call takes (from its episodes' clock)."""
    return round(float(lane.batch.bind("time")[0]) / lane.sim.scenario.control_dt)


def _corrupted_lanes(monkeypatch, corruptions: dict[int, tuple[int, object]]) -> None:
    """Make every lane's physics (the function its kernel calls) end, at the control step
    corruptions[episode][0], with corruptions[episode][1](arrays, row, index) applied to
    that episode's row of the lane."""

    def make_step(lane, mjb_step):
        def step(*call):
            at = _control_step(lane)
            failed = mjb_step(*call)
            for episode, (at_step, corrupt) in corruptions.items():
                if lane.first <= episode < lane.first + lane.n and at == at_step:
                    corrupt(lane.bound_arrays(), episode - lane.first, lane.sim.index)
            return failed

        return step

    _lanes_physics(monkeypatch, make_step)


def _nan_velocity(arrays, row, index) -> None:
    arrays["qvel"][row, index.root_qvel[0]] = np.nan


def _inf_position(arrays, row, index) -> None:
    arrays["qpos"][row, index.root_qpos[1] + 1] = np.inf


def _clock_reset(arrays, row, index) -> None:
    arrays["time"][row] = 0.0


def _warning(arrays, row, index) -> None:
    arrays["warnings"][row, int(mujoco.mjtWarning.mjWARN_BADQACC)] += 1


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("corrupt", [_nan_velocity, _inf_position, _clock_reset, _warning])
def test_the_compiled_engine_stops_a_failing_episode_as_the_host_checks_do(
    corrupt, threads, monkeypatch
):
    """The compiled engine's observe kernel flags the episode (`engine.step.physics_flag`),
    and the host's checks then name it: the reference engine's error, word for word, on
    one MuJoCo thread (one lane) and on 2 (four lanes of one episode but the last)."""
    from museum_mj.episode import run_episodes

    sc, seeds = Scenario.preset("1t2r"), [5, 6, 7]
    batch = MujocoBackend(sc, seeds, 1)
    _corrupted(batch, 3, corrupt)
    with pytest.raises(SimulationDiverged) as info:
        run_episodes(sc, "apf", batch, seeds, 10, engine="reference")
    want = str(info.value)
    assert "episode 1 (seed 6) at control step 3," in want
    batch = MujocoBackend(sc, seeds, threads)
    _corrupted_lanes(monkeypatch, {1: (3, corrupt)})  # the compiled engine steps in lanes
    with pytest.raises(SimulationDiverged) as info:
        run_episodes(sc, "apf", batch, seeds, 10, engine="compiled")
    assert str(info.value) == want
    assert batch.step_count == 3  # stopped at the failing step


@pytest.mark.parametrize(("early", "late"), [(0, 2), (2, 0)])
def test_lanes_failing_at_different_steps_raise_the_earliest_as_one_batch_would(
    early, late, monkeypatch
):
    """Episodes in different lanes fail at steps 2 and 5: the lanes raise the step-2 one,
    whichever lane it is in, as the single batch (on the reference engine) does."""
    from museum_mj.episode import run_episodes

    sc, seeds = Scenario.preset("1t2r"), [5, 6, 7, 8]
    batch = MujocoBackend(sc, seeds, 1)
    _corrupted(batch, 2, _nan_velocity, episode=early)
    with pytest.raises(SimulationDiverged) as info:
        run_episodes(sc, "apf", batch, seeds, 10, engine="reference")
    want = str(info.value)
    assert f"episode {early} (seed {seeds[early]}) at control step 2," in want
    batch = MujocoBackend(sc, seeds, 2)
    _corrupted_lanes(monkeypatch, {early: (2, _nan_velocity), late: (5, _warning)})
    with pytest.raises(SimulationDiverged) as info:
        run_episodes(sc, "apf", batch, seeds, 10, engine="compiled")
    assert str(info.value) == want


@pytest.mark.parametrize("threads", [1, 2])
def test_the_compiled_engine_leaves_a_healthy_batch_to_its_kernel(monkeypatch, threads):
    """No host check runs while no episode is flagged: the kernel's pass is the check (on
    one MuJoCo thread, and in lanes)."""
    from museum_mj.episode import run_episodes

    sc, seeds = Scenario.preset("3t3r", group="heterogeneous"), [1, 2]
    batch = MujocoBackend(sc, seeds, threads)
    host = []
    from museum_mj.sim.backends import mujoco_checks

    check = mujoco_checks.physics_failure

    def spy(*args):
        host.append("check")
        return check(*args)

    monkeypatch.setattr(mujoco_checks, "physics_failure", spy)
    run_episodes(sc, "learning", batch, seeds, 60, engine="compiled")
    assert host == []
    run_episodes(sc, "learning", batch, seeds, 2, engine="reference")
    assert host == ["check"] * 2  # the reference engine's path checks on the host


def test_an_error_in_one_lane_stops_every_lane_and_is_raised(monkeypatch):
    """Not a divergence (a bug, an interrupt): raised as it is, after every lane stops."""
    from museum_mj.engine import state
    from museum_mj.engine.world_arrays import BLOCK
    from museum_mj.episode import run_episodes

    sc, seeds = Scenario.preset("1t2r"), [5, 6, 7, 8, 9]
    batch = MujocoBackend(sc, seeds, 2)
    draw_into = state.draw_into
    blocks = []

    def broken(d, sc, streams, learning, first=0) -> None:
        blocks.append(first)
        if first == 0 and blocks.count(0) == 2:  # lane 0's second block
            raise KeyError("a bug")
        draw_into(d, sc, streams, learning, first)

    monkeypatch.setattr(state, "draw_into", broken)
    with pytest.raises(KeyError, match="a bug"):
        run_episodes(sc, "apf", batch, seeds, 4 * BLOCK, engine="compiled")
    # the lanes stopped with it, not at the end (a lane may have run ahead while the failing
    # one was held: the scheduler orders only the lanes waiting for a thread)
    assert batch.step_count == BLOCK
    assert max(lane.step_count for lane in batch._lanes) < 4 * BLOCK


def test_mujoco_raising_in_a_lane_is_named_with_its_step_and_episodes(monkeypatch):
    """MuJoCo raising on an episode inside the lane kernel's physics (`mjb_step` counts it,
    as its status row says): the lane stops there, and the run raises MuJoCo's error at
    that control step, for that episode of the whole batch."""
    from museum_mj.episode import run_episodes

    def make_step(lane, mjb_step):
        def step(*call):
            at = _control_step(lane)
            failed = mjb_step(*call)
            if lane.first <= 2 < lane.first + lane.n and at == 3:  # episode 2, step 3
                lane.batch.status[2 - lane.first] = 1
                return failed + 1
            return failed

        return step

    _lanes_physics(monkeypatch, make_step)
    sc, seeds = Scenario.preset("1t2r"), [5, 6, 7, 8]
    batch = MujocoBackend(sc, seeds, 2)
    with pytest.raises(SimulationDiverged) as info:
        run_episodes(sc, "apf", batch, seeds, 10, engine="compiled")
    assert str(info.value).startswith("MuJoCo error at step 3: MuJoCo raised in 1 of 4 "
                                      "simulations (2)"), str(info.value)  # fmt: skip
    assert batch.step_count == 3
