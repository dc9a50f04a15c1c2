"""The MuJoCo Warp backend (issue 17): small batches (4 worlds x 50 steps) on Warp's CPU device.

Every test but the first needs the `[warp]` extra and skips without it. They all use 1t2r:
MuJoCo Warp compiles its kernels per model, about a minute the first time (then about 5 s
from Warp's kernel cache), and `tests/test_backend_table.py` builds every backend on 1t2r.

Per-step tolerances (`test_one_physics_step_agrees_with_c_mujoco`): both engines step once
from the same state (C MuJoCo's, after 40 control steps of random wheel commands, rounded to
float32), robots on the floor only. Positions within 1e-5 m: float32 spacing is 2.4e-7 m at
2 m, the walls; measured at most 2.5e-7 over 1226 such states (experiments/results/mjwarp).
Velocities within 1e-3 m/s or rad/s: float32 keeps 7 digits of wheel speeds up to 10 rad/s
(1e-6), and the solver's float32 residual changes a step's velocity by dt f_err / m; measured
median 1e-6, at most 2.1e-4 (a wheel between sticking and slipping). Normal forces of each
wheel and caster within 1e-2 N of loads near 1 and 2 N: measured median 1e-5 N, at most
2.2e-3 N. A chassis touching a wall or another chassis is not compared: MuJoCo Warp's own
collision code makes other contacts there (FIDELITY.md).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from museum_mj.sim import backend_table
from museum_mj.sim.scenario import ConfigError, Scenario

REPO = Path(__file__).resolve().parents[1]
E, STEPS = 4, 50

WITHOUT_THE_EXTRA = """
import sys
sys.modules["mujoco_warp"] = None  # as if the extra were not installed
from museum_mj.run import main
sys.exit(main(["--backend", "mjwarp", "--device", "cpu", "--steps", "5", "--out", sys.argv[1]]))
"""


def test_without_the_extra_mjwarp_exits_2_in_one_line_naming_the_install(tmp_path):
    result = subprocess.run(
        [sys.executable, "-c", WITHOUT_THE_EXTRA, str(tmp_path)],
        capture_output=True, text=True, timeout=120, cwd=REPO,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "mjwarp" in lines[0] and "pip install 'museum_mj[warp]'" in lines[0]


SWEEP_WITHOUT_THE_EXTRA = """
import sys
sys.modules["mujoco_warp"] = None
from museum_mj.sweep import main
sys.exit(main([sys.argv[1], "--out", sys.argv[2]]))
"""

GRID = """
name = "mjwarp_smoke"
scenarios = ["1t2r"]
groups = ["homogeneous"]
modes = ["learning"]
backends = ["kinematic", "mjwarp"]
episodes = 2
steps = 20
"""


def test_a_sweep_naming_mjwarp_without_the_extra_exits_2_in_one_line(tmp_path):
    (tmp_path / "grid.toml").write_text(GRID)
    result = subprocess.run(
        [sys.executable, "-c", SWEEP_WITHOUT_THE_EXTRA, str(tmp_path / "grid.toml"),
         str(tmp_path / "out")],
        capture_output=True, text=True, timeout=120, cwd=REPO,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        "museum_mj.sweep: error: backend 'mjwarp': needs MuJoCo Warp, which is not installed: "
        "pip install 'museum_mj[warp]'"
    ]


def test_mjwarp_is_opt_in_physical_float32_and_not_part_of_both():
    caps = backend_table.capabilities("mjwarp")
    assert caps.physical and caps.opt_in and caps.float_bits == 32 and caps.threads == "pool"
    assert "mjwarp" not in backend_table.paired()
    assert "mjwarp" not in backend_table.physical()
    assert "mjwarp" in backend_table.physical(opt_in=True)


def test_device_choice_is_checked_and_restored(monkeypatch):
    monkeypatch.delenv(backend_table.DEVICE_VARIABLE, raising=False)
    with pytest.raises(ConfigError, match="--device"), backend_table.device("tpu"):
        pass
    with backend_table.device("cpu"):
        assert os.environ[backend_table.DEVICE_VARIABLE] == "cpu"
    assert backend_table.DEVICE_VARIABLE not in os.environ


@pytest.fixture(scope="module")
def mjwarp():
    """The backend's module (skips the tests below without the extra)."""
    pytest.importorskip("mujoco_warp", reason="MuJoCo Warp absent: pip install 'museum_mj[warp]'")
    from museum_mj.sim.backends import mjwarp

    return mjwarp


@pytest.fixture(scope="module")
def sc() -> Scenario:
    return Scenario.preset("1t2r")


def test_a_batch_runs_on_the_cpu_and_reports_its_device(mjwarp, sc):
    sim = mjwarp.MjwarpBackend(sc, list(range(E)), device="cpu")
    assert sim.device == "cpu" and sim.warp_device == "cpu"
    start = sim.robot_poses()
    rng = np.random.default_rng(0)
    for _ in range(STEPS):
        sim.set_wheel_speeds(rng.uniform(0, 6, (E, sc.n_robots, 2)))
        sim.step()
    moved = np.hypot(*(sim.robot_poses() - start)[..., :2].transpose(2, 0, 1))
    assert (moved > 0.05).all()  # every robot drove forward
    assert np.all(sim.robot_tilt() < 0.05)  # upright on its wheels and casters
    assert sim.chassis_velocity().shape == (E, sc.n_robots, 3)
    assert sim.time == pytest.approx(STEPS * sc.control_dt)
    assert sim.host_bytes()["out"] == E * (sim.model.nq + 1) * 4


def test_one_physics_step_agrees_with_c_mujoco(mjwarp, sc):
    """Poses, velocities and wheel contact forces after one step from the same state, within
    the float32 tolerances of the module docstring."""
    import mujoco
    import mujoco_warp as mjw

    from museum_mj.engine._warp import wp
    from museum_mj.sim.backends import make_batch

    seeds = list(range(E))
    ref = make_batch(sc, "mujoco", seeds)
    rng = np.random.default_rng(1)
    for _ in range(40):
        ref.set_wheel_speeds(rng.uniform(-8, 8, (E, sc.n_robots, 2)))
        ref.step()
    datas = [ref.get_data(e) for e in range(E)]
    sim = mjwarp.MjwarpBackend(sc, seeds, device="cpu")
    d = sim.data
    for key in ("qpos", "qvel", "ctrl", "qacc_warmstart", "mocap_pos"):
        values = np.stack([getattr(x, key) for x in datas]).astype(np.float32)
        getattr(d, key).assign(values)
    for x in datas:
        x.qpos[:] = x.qpos.astype(np.float32)  # the same start, to the last bit
        x.qvel[:] = x.qvel.astype(np.float32)
        mujoco.mj_step(ref.model, x)
    with wp.ScopedDevice("cpu"):
        mjw.step(sim.warp_model, d)
    ix = sim.index
    for e, x in enumerate(datas):
        got = sim.get_data(e)
        free = ix.root_qpos[:, None] + np.arange(3)
        assert np.abs(got.qpos[free] - x.qpos[free]).max() < 1e-5
        assert np.abs(got.qvel - x.qvel).max() < 1e-3
        forces = mjwarp.contact_normal_forces
        mine, theirs = forces(sim.model, got), forces(ref.model, x)
        assert mine.keys() == theirs.keys() and len(mine) == 4 * sc.n_robots
        for pair, force in theirs.items():
            assert force > 0.5  # each wheel and caster carries part of the robot
            assert mine[pair] == pytest.approx(force, abs=1e-2)


def test_the_same_seeds_give_the_same_episodes_twice(mjwarp, sc):
    from museum_mj.episode import run_episodes

    seeds = [3, 1, 4, 1]
    first, second = (
        run_episodes(sc, "learning", mjwarp.MjwarpBackend(sc, seeds, device="cpu"), seeds, STEPS)
        for _ in range(2)
    )
    assert [r.metrics for r in first] == [r.metrics for r in second]
    assert [r.seed for r in first] == seeds
    assert first[1].metrics == first[3].metrics  # seed 1 twice in one batch: one episode


@pytest.mark.parametrize(
    "corrupt, message",
    [
        (lambda d: d.qvel.numpy().__setitem__((2, 0), np.nan), "non-finite.*episode 2"),
        (lambda d: d.time.numpy().__setitem__(1, 5.0), "clock is off.*episode 1"),
        (lambda d: d.overflow.numpy().__setitem__(3, 1), "overflow NEFC in episode 3"),
    ],
    ids=["nan", "clock", "overflow"],
)
def test_a_corrupted_world_is_a_divergence_naming_its_episode(mjwarp, sc, corrupt, message):
    from museum_mj.sim.backends import SimulationDiverged

    sim = mjwarp.MjwarpBackend(sc, list(range(E)), device="cpu")
    sim.step()
    corrupt(sim.data)  # the CPU device's arrays are host memory: numpy() is a view
    with pytest.raises(SimulationDiverged, match=message):
        sim.step()


def test_contact_buffers_hold_what_the_museum_needs(mjwarp, sc):
    contacts, rows = mjwarp.contact_buffers(sc.n_robots)
    sim = mjwarp.MjwarpBackend(sc, list(range(E)), device="cpu")
    sim.step()
    assert sim.data.naconmax == E * contacts and sim.data.njmax == rows
    assert int(sim.data.nacon.numpy()[0]) == E * 4 * sc.n_robots  # resting: 4 per robot
    assert contacts >= 4 * 4 * sc.n_robots  # 4 times the resting need


def test_run_on_mjwarp_with_device_cpu(mjwarp, tmp_path, capsys):
    from museum_mj.run import main

    assert main(["--backend", "mjwarp", "--device", "cpu", "--steps", "20",
                 "--out", str(tmp_path), "--json"]) == 0  # fmt: skip
    assert '"backend": "mjwarp"' in capsys.readouterr().out


def test_bench_of_mjwarp_reports_cpu_figures_and_the_absent_gpu(mjwarp, monkeypatch, capsys):
    from museum_mj.lab import bench, bench_mjwarp
    from museum_mj.lab import grid as grids

    monkeypatch.setattr(bench_mjwarp, "SCENARIOS", ("1t2r",))
    monkeypatch.setattr(bench_mjwarp, "BATCHES", (2, 8))
    monkeypatch.setattr(grids, "BATCH_EPISODES", 4)
    assert bench.main(["--backend", "mjwarp", "--device", "cpu", "--quick"]) == 0
    text = capsys.readouterr().out
    assert "1t2r on cpu" in text and "episode-steps/s" in text and "host traffic" in text
    if bench_mjwarp._cuda() is None:
        assert "GPU absent" in text
    assert bench.main(["--backend", "kinematic"]) == 2  # the twin has no batch physics
    assert "not a physical backend" in capsys.readouterr().err


def test_step_arrays_retraces_step_with_bit_for_bit(mjwarp, sc):
    """Commands and poses as Warp arrays (the engine's float64, its CPU device), copied by
    kernels: the same worlds and the same poses as through NumPy."""
    from museum_mj.engine._warp import wp

    seeds = list(range(E))
    host, linked = (mjwarp.MjwarpBackend(sc, seeds, device="cpu") for _ in range(2))
    wheels = wp.zeros((E, sc.n_robots, 2), dtype=wp.float64, device="cpu")
    targets = wp.zeros((E, sc.n_targets, 2), dtype=wp.float64, device="cpu")
    poses = wp.zeros((E, sc.n_robots, 3), dtype=wp.float64, device="cpu")
    rng = np.random.default_rng(2)
    for _ in range(STEPS):
        w, t = rng.uniform(-8, 8, wheels.shape), rng.uniform(-1.5, 1.5, targets.shape)
        wheels.numpy()[:], targets.numpy()[:] = w, t
        host.step_with(w, t)
        linked.step_arrays(wheels, targets, poses)
        assert np.array_equal(poses.numpy(), host.robot_poses())
    assert np.array_equal(linked.data.qpos.numpy(), host.data.qpos.numpy())
    assert linked.step_count == host.step_count == STEPS


def test_cuda_asked_for_without_one_is_exit_2_in_one_line(mjwarp, tmp_path, capsys):
    from museum_mj.engine._warp import wp
    from museum_mj.run import main

    if wp.is_cuda_available():
        pytest.skip("this machine has a CUDA device")
    assert main(["--backend", "mjwarp", "--device", "cuda", "--steps", "5",
                 "--out", str(tmp_path)]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["museum_mj.run: error: device: 'cuda' asked for, but Warp finds no CUDA "
                   "device here"]  # fmt: skip


def test_both_engines_give_the_same_mjwarp_episodes(mjwarp, sc):
    """The compiled engine steps MuJoCo Warp on its own arrays (`step_arrays`); the
    reference engine through `step_with`: the same episodes, every metric and the trace."""
    from museum_mj.episode import run_episodes

    runs = {
        e: run_episodes(sc, "learning", "mjwarp", [0, 1], 60, record_trace=True, engine=e)
        for e in ("compiled", "reference")
    }
    for a, b in zip(runs["compiled"], runs["reference"], strict=True):
        assert {**a.summary(), "engine": ""} == {**b.summary(), "engine": ""}
        np.testing.assert_array_equal(a.weight_trace, b.weight_trace)
