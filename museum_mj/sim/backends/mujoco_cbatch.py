"""A one-thread MuJoCo batch through MuJoCo's C batch API (`mjbatch.h`, in the `mujoco`
wheel's own libmujoco), for a lane (`mujoco_lanes.Lane`) whose physics compiled code calls.

`CBatch` is what `mujoco.batch.Batch(model, n, 1)` is, the same C object under it, with one
thing more: the address of the C batch (`address`) and of `mjb_step` (`MJB_STEP`), so that the
compiled engine's lane kernel (`museum_mj.engine.step.lane_block_kernel`) steps the lane's
physics itself, a block of control steps per launch, with no call back into Python between
them. Its state rows, warning counters and per-simulation status are the C batch's own memory,
seen as NumPy arrays in place, laid out as `mujoco.batch.Batch`'s (`bind`, `warning`,
`status`), so a lane steps an episode bit for bit as the Python batch does.

Why not the Python batch: it does not give its C batch's address, and the compiled lane
kernel needs it.
"""

from __future__ import annotations

import ctypes
import glob
import os
import weakref

import mujoco
import mujoco.batch
import numpy as np

# The fields of MjData kept in the state rows that the engine reads or writes, by their
# mjtState bit (mujoco.batch.Batch binds the same fields the same way)
_STATE = {
    "time": mujoco.mjtState.mjSTATE_TIME,
    "qpos": mujoco.mjtState.mjSTATE_QPOS,
    "qvel": mujoco.mjtState.mjSTATE_QVEL,
    "ctrl": mujoco.mjtState.mjSTATE_CTRL,
    "mocap_pos": mujoco.mjtState.mjSTATE_MOCAP_POS,
}


class _Config(ctypes.Structure):  # mjBatchConfig
    _fields_ = [("nthread", ctypes.c_int), ("persistent", ctypes.c_ubyte)]


def _library() -> ctypes.CDLL:
    """The libmujoco the `mujoco` package loaded (the same file, so the same library)."""
    here = os.path.dirname(mujoco.__file__)
    found = [p for p in glob.glob(os.path.join(here, "libmujoco.so*")) if "filament" not in p]
    if not found:
        raise ImportError(f"no libmujoco.so beside the mujoco package in {here}")
    lib = ctypes.CDLL(found[0])
    p, i = ctypes.c_void_p, ctypes.c_int
    for name, restype, argtypes in (
        ("mjb_makeBatch", p, [p, i, ctypes.POINTER(_Config), ctypes.c_char_p, i]),
        ("mjb_deleteBatch", None, [p]),
        ("mjb_nstate", i, [p]),
        ("mjb_state", p, [p]),
        ("mjb_stateComponent", p, [p, i, ctypes.POINTER(i)]),
        ("mjb_warning", p, [p]),
        ("mjb_status", p, [p]),
        ("mjb_error", ctypes.c_char_p, [p, i]),
        ("mjb_step", i, [p, p, i, i, i]),
    ):
        f = getattr(lib, name)
        f.restype, f.argtypes = restype, argtypes
    return lib


_LIB = _library()
MJB_STEP: int = ctypes.cast(_LIB.mjb_step, ctypes.c_void_p).value or 0  # mjb_step's address
# the C type of mjb_step(batch, status, nstatus, nstep, stage), and of a function in its place
STEP_FUNCTION = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                 ctypes.c_int, ctypes.c_int)  # fmt: skip
_NWARNING = mujoco.mjtWarning.mjNWARNING.value
# MuJoCo's clock for its per-stage timers (mjData.timer) as this module found it: the one the
# `mujoco` package installs at its import (a C function of its own, which Python's
# `mujoco.get_mjcb_time` does not show), unless a user had set one before
_TIMER = ctypes.c_void_p.in_dll(_LIB, "mjcb_time")
_PACKAGE_CLOCK = _TIMER.value


def stage_timers(on: bool) -> None:
    """MuJoCo's per-stage timers (the durations in mjData.timer) on or off in this process.

    The `mujoco` package installs a clock as MuJoCo's `mjcb_time` when imported, and MuJoCo
    then reads it twice around each stage of every physics step: in CPU samples of a museum
    batch, 4.6 % in `clock_gettime` and 1.6 % in the package's clock function (README,
    Performance). Off, mjcb_time is NULL: the stages' call counts still advance, their
    durations stay 0, and the physics is the same bit for bit. `MujocoBackend` turns them
    off (`drop_package_clock`), since nothing in museum_mj reads the durations;
    `stage_timers(True)` gives the package's clock back (for MuJoCo's viewer profiler, say)."""
    _TIMER.value = _PACKAGE_CLOCK if on else None


def drop_package_clock() -> None:
    """`stage_timers(False)` if MuJoCo's clock is the one the `mujoco` package installed
    (none of the user's is set); a clock of the user's (`mujoco.set_mjcb_time`) is kept, and
    times the stages."""
    if mujoco.get_mjcb_time() is None:
        stage_timers(False)


class CBatch:
    """n simulations of a copy of `model` on one thread (the caller's), non-persistent, as
    `mujoco.batch.Batch(model, n, 1)`: what a lane needs of it."""

    def __init__(self, model: mujoco.MjModel, n: int):
        error = ctypes.create_string_buffer(1000)
        address = _LIB.mjb_makeBatch(model._address, n, ctypes.byref(_Config(1, 0)), error,
                                     len(error))  # fmt: skip
        if not address:
            raise RuntimeError(f"MuJoCo could not make a batch of {n}: {error.value.decode()}")
        self.address: int = address  # the mjBatch*
        self.n, self.model = n, model
        self.memory = _Memory(address)  # freed when neither this nor a view of it is left
        nstate = _LIB.mjb_nstate(address)
        self.state = self.memory.view(_LIB.mjb_state(address), np.float64, (n, nstate))
        self.warning = self.memory.view(_LIB.mjb_warning(address), np.int32, (n, _NWARNING, 2))
        self.status = self.memory.view(_LIB.mjb_status(address), np.int32, (n,))
        self._template = mujoco.MjData(model)  # the fields' shapes

    def bind(self, name: str) -> np.ndarray:
        """The (n, ...) view of a state field in the rows, as `mujoco.batch.Batch.bind`."""
        size = ctypes.c_int()
        first = _LIB.mjb_stateComponent(self.address, int(_STATE[name]), ctypes.byref(size))
        offset = (first - self.state.ctypes.data) // self.state.itemsize
        view = self.state[:, offset : offset + size.value]
        if name == "time":
            return view[:, 0]
        return view.reshape(self.n, *getattr(self._template, name).shape)

    def error(self, sim: int) -> str:
        """MuJoCo's message for simulation `sim`'s last call, "" if it raised none."""
        return (_LIB.mjb_error(self.address, sim) or b"").decode()

    def step(self, nstep: int) -> None:
        """nstep calls to mj_step of every simulation, as `mujoco.batch.Batch.step`; raises
        `mujoco.batch.SimulationError` naming the simulations where MuJoCo raised (they keep
        the state they had before the call)."""
        if _LIB.mjb_step(self.address, None, 0, nstep, 0):
            failed = np.flatnonzero(self.status)
            raise mujoco.batch.SimulationError(failed, self.error(int(failed[0])), self.n)


class _Memory:
    """A C batch's memory, freed (`mjb_deleteBatch`) when this object goes: every array of it
    keeps it alive (`view`), so no view outlives the memory it shows."""

    def __init__(self, address: int):
        weakref.finalize(self, _LIB.mjb_deleteBatch, address)

    def view(self, address: int, dtype: type, shape: tuple[int, ...]) -> np.ndarray:
        """The memory at `address` as an array of `shape`, in place."""
        count = int(np.prod(shape))
        buffer = (ctypes.c_byte * (count * np.dtype(dtype).itemsize)).from_address(address)
        buffer._memory = self  # type: ignore[attr-defined]
        return np.frombuffer(buffer, dtype=dtype).reshape(shape)
