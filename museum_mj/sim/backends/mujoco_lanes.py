"""A MuJoCo batch split into lanes: contiguous shares of its episodes, each on a one-thread
C batch of its own (`mujoco_cbatch.CBatch`), which the threads of MuJoCo's pool step with no
barrier between them (`museum_mj.sim.lanes.step_lanes`: each takes the lane furthest behind
and runs its next step). For the compiled engine a lane's step is a block of control steps in
one launch of its lane kernel, which calls the lane's physics itself
(`museum_mj.engine.lanes`); the bench's replay steps a lane's physics from the host
(`Lane.step_physics`).

`MujocoBackend.lanes(k)` copies the batch's state rows into the lanes on entry and back on
exit, so the backend holds each episode's state after the run as if it had stepped it itself:
a non-persistent batch carries nothing but its state rows from one call to the next, so a
lane steps each episode exactly as the whole batch would, bit for bit.

Why: MuJoCo's own pool splits every call over its threads and waits for the slowest, and the
host's work between calls (the controllers) runs on one core while the others wait. Lanes
never wait for each other, and with two lanes per thread (`LANES_PER_THREAD`) a thread that
another job slows takes fewer steps instead of holding the others back.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import Any, Protocol

import mujoco
import mujoco.batch
import numpy as np

from museum_mj.sim.backends import mujoco_checks
from museum_mj.sim.backends.mujoco_cbatch import MJB_STEP, STEP_FUNCTION, CBatch
from museum_mj.sim.lanes import LaneFailure
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.world import WorldIndex


class LanedBackend(Protocol):
    """What a lane reads of the backend it splits (`mujoco.MujocoBackend`)."""

    model: mujoco.MjModel
    index: WorldIndex  # the robots' and targets' addresses in MuJoCo's arrays
    scenario: Scenario
    seeds: list[int]
    n_episodes: int
    step_count: int
    _batch: mujoco.batch.Batch
    _clock_tolerance: float
    _substeps: int  # physics steps per control step
    _physics_dt: float  # s

    def _where(self, episode: int, step: int | None = None) -> str: ...

    def _clock(self, step: int | None = None) -> float: ...


class Lane:
    """Episodes first .. first + n - 1 of a `MujocoBackend` on a one-thread batch."""

    def __init__(self, sim: LanedBackend, first: int, n: int):
        self.sim, self.first, self.n = sim, first, n
        self.batch = CBatch(sim.model, n)
        # the address of what the lane's kernel calls for the physics of all its episodes:
        # mjb_step, or a function in its place (`step_through`)
        self.physics_step = MJB_STEP
        self._warnings_seen = np.zeros((n, mujoco.mjtWarning.mjNWARNING.value), dtype=np.int64)
        self.step_count = 0

    def step_through(self, function: Callable[[int, int, int, int, int], int]) -> None:
        """Make the lane's kernel call `function` for its physics in place of mjb_step: a
        Python function of mjb_step's arguments (batch, status, nstatus, nstep, stage) that
        returns how many simulations failed, as it does (a test's that corrupts a step, an
        experiment's that steps none). The callback lives as long as the lane."""
        self._stand_in = STEP_FUNCTION(function)
        self.physics_step = ctypes.cast(self._stand_in, ctypes.c_void_p).value

    def load(self) -> None:
        """The backend's state rows of this lane's episodes into the lane."""
        self.batch.state[:] = self.sim._batch.state[self.first : self.first + self.n]
        self._warnings_seen[:] = mujoco_checks.warning_counts(self.batch.warning)
        self.step_count = self.sim.step_count

    def store(self) -> None:
        """The lane's state rows back into the backend."""
        self.sim._batch.state[self.first : self.first + self.n] = self.batch.state

    def bound_arrays(self) -> dict[str, Any]:
        """`MujocoBackend.bound_arrays` of the lane (row i is the backend's episode first + i),
        and "first": the lane's first episode."""
        ix, b = self.sim.index, self.batch
        return {"qpos": b.bind("qpos"), "ctrl": b.bind("ctrl"), "mocap": b.bind("mocap_pos"),
                "root_qpos": ix.root_qpos, "wheel_ctrl": ix.wheel_ctrl,
                "target_mocap": ix.target_mocap, "qvel": b.bind("qvel"), "time": b.bind("time"),
                "warnings": mujoco_checks.warning_counts(b.warning),
                "warnings_seen": self._warnings_seen,
                "clock_tolerance": self.sim._clock_tolerance, "first": self.first}  # fmt: skip

    def write_commands(self, wheel_speeds: np.ndarray, target_positions: np.ndarray) -> None:
        """`MujocoBackend.write_commands` for the lane's episodes: (n, R, 2) rad/s, (n, M, 2) m."""
        mujoco_checks.write_commands(self.batch.bind("ctrl"), self.batch.bind("mocap_pos"),
                                     self.sim.index, wheel_speeds, target_positions)  # fmt: skip

    def step_physics(self) -> None:
        """`scenario.substeps` physics steps of the lane's episodes, nothing else (the bench's
        replay from the host; the compiled engine's lane kernel calls `physics_step`)."""
        self.batch.step(nstep=self.sim._substeps)

    def failure(self, step: int, lane_step: int) -> LaneFailure:
        """The failure of the lane stopped by its kernel after its physics at control step
        `step` (MuJoCo raised, or the kernel flagged an episode), as one batch's checks name
        it: MuJoCo's error first, then the host's checks (`mujoco_checks.physics_failure`).
        `lane_step`: the scheduler's step of the lane that stopped (its block)."""
        sim = self.sim
        raised = np.flatnonzero(self.batch.status)
        if raised.size:
            ids = raised + self.first  # as the whole batch names them
            whole = mujoco.batch.SimulationError(ids, self.batch.error(int(raised[0])),
                                                 sim.n_episodes)  # fmt: skip
            message = f"MuJoCo error at step {step}: {whole}"
            return LaneFailure(step, -1, int(ids[0]), message, lane_step)
        found = mujoco_checks.physics_failure(self.bound_arrays(), sim._clock(step),
                                lambda e: sim._where(self.first + e, step))  # fmt: skip
        if found is None:  # the kernel's flag and the checks test the same things
            raise RuntimeError(
                f"an episode was flagged at control step {step} but passes every check: "
                "the kernel's checks and the host's disagree"
            )
        return LaneFailure(step, found[0], self.first + found[1], found[2], lane_step)


LANES_PER_THREAD = 2  # lanes per thread: a thread slowed by another job takes fewer steps
