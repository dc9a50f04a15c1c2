"""MuJoCo's C batch through ctypes (`museum_mj.sim.backends.mujoco_cbatch`), which a lane's
kernel steps: the same simulations as `mujoco.batch.Batch`, bit for bit, laid out alike, and
its memory kept as long as any view of it."""

from __future__ import annotations

import ctypes
import gc
import itertools
import weakref

import mujoco
import mujoco.batch
import numpy as np

from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.backends.mujoco_cbatch import CBatch, stage_timers
from museum_mj.sim.scenario import Scenario

FIELDS = ("time", "qpos", "qvel", "ctrl", "mocap_pos")


def _moving_backend() -> MujocoBackend:
    sim = MujocoBackend(Scenario.preset("1t2r"), [3, 4, 5], 1)
    sim.set_wheel_speeds(np.linspace(-8.0, 8.0, 12).reshape(3, 2, 2))
    for _ in range(20):
        sim.step()
    return sim


def test_a_c_batch_steps_as_mujocos_python_batch_bit_for_bit() -> None:
    sim = _moving_backend()
    ours, theirs = CBatch(sim.model, 3), mujoco.batch.Batch(sim.model, 3, 1)
    assert ours.state.shape == theirs.state.shape
    ours.state[:] = sim._batch.state
    theirs.state[:] = sim._batch.state
    for name in FIELDS:  # views of the state rows, shaped as the Python batch's
        np.testing.assert_array_equal(ours.bind(name), theirs.bind(name), err_msg=name)
        assert np.shares_memory(ours.bind(name), ours.state), name
    ours.bind("qvel")[1, 0] = theirs.bind("qvel")[1, 0] = np.nan  # a warning, on DOF 0
    ours.step(7)
    theirs.step(nstep=7)
    np.testing.assert_array_equal(ours.state, theirs.state)
    np.testing.assert_array_equal(ours.warning, theirs.warning)
    assert ours.warning[1, int(mujoco.mjtWarning.mjWARN_BADQVEL), 1] == 1  # its count
    np.testing.assert_array_equal(ours.status, theirs.status)
    assert ours.error(1) == theirs.error(1) == ""


def test_a_c_batch_is_freed_only_when_no_view_of_it_is_left() -> None:
    batch = CBatch(_moving_backend().model, 2)
    alive = weakref.ref(batch.memory)
    qpos, state = batch.bind("qpos"), batch.state[:, :]
    del batch
    gc.collect()
    assert alive() is not None  # a view keeps the C memory it shows
    qpos[:] = 1.0  # which is still the batch's state rows
    assert (state[:, 1:8] == 1.0).all()
    del qpos, state
    gc.collect()
    assert alive() is None


def _driven(model: mujoco.MjModel, steps: int) -> mujoco.MjData:
    """Data of `model` after `steps` physics steps with its wheels driven."""
    data = mujoco.MjData(model)
    data.ctrl[:] = np.linspace(-6.0, 8.0, data.ctrl.size)
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return data


def test_stage_timers_only_time_the_stages_and_the_backend_turns_them_off() -> None:
    step = mujoco.mjtTimer.mjTIMER_STEP
    try:
        stage_timers(True)
        model = MujocoBackend(Scenario.preset("1t2r"), [3], 1).model  # turns them off
        built = _driven(model, 30)
        stage_timers(True)
        on = _driven(model, 30)
        stage_timers(False)
        off = _driven(model, 30)
    finally:
        stage_timers(False)
    assert built.timer[step].number == on.timer[step].number == off.timer[step].number == 30
    assert on.timer[step].duration > 0.0  # only with the package's clock are they timed
    assert built.timer[step].duration == off.timer[step].duration == 0.0
    for name in ("time", "qpos", "qvel"):  # and the physics is the same, bit for bit
        np.testing.assert_array_equal(getattr(on, name), getattr(off, name), err_msg=name)


def test_the_backend_keeps_a_clock_of_the_users() -> None:
    ticks = itertools.count()
    clock = ctypes.CFUNCTYPE(ctypes.c_double)(lambda: float(next(ticks)))  # a C callback
    try:
        mujoco.set_mjcb_time(clock)
        model = MujocoBackend(Scenario.preset("1t2r"), [3], 1).model
        timed = _driven(model, 3)
    finally:
        mujoco.set_mjcb_time(None)  # the package's clock again
        stage_timers(False)
    assert timed.timer[mujoco.mjtTimer.mjTIMER_STEP].duration > 0.0
