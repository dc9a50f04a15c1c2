"""A MuJoCo batch split into lanes: contiguous shares of its episodes, each on a one-thread
`mujoco.batch.Batch` of its own, which the threads of MuJoCo's pool step with no barrier
between them (`museum_mj.sim.lanes.step_lanes`: each takes the lane furthest behind and runs
its next step, physics and for the compiled engine its controllers and checks).

`MujocoBackend.lanes(k)` copies the batch's state rows into the lanes on entry and back on
exit, so the backend holds each episode's state after the run as if it had stepped it itself:
a non-persistent batch carries nothing else from one call to the next (`STATE_FIELDS`), so a
lane steps each episode exactly as the whole batch would, bit for bit.

Why: MuJoCo's own pool splits every call over its threads and waits for the slowest, and the
host's work between calls (the compiled controllers) runs on one core while the others wait.
In lanes, one lane's controllers run while another lane's physics does, and with two lanes
per thread (`LANES_PER_THREAD`) a thread that another job slows takes fewer steps instead of
holding the others back.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import mujoco
import mujoco.batch
import numpy as np

from museum_mj.sim.backends import mujoco_checks
from museum_mj.sim.backends.mujoco_checks import STATE_FIELDS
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

    def _where(self, episode: int, step: int | None = None) -> str: ...

    def _clock(self, step: int | None = None) -> float: ...


class Lane:
    """Episodes first .. first + n - 1 of a `MujocoBackend` on a one-thread batch."""

    def __init__(self, sim: LanedBackend, first: int, n: int):
        self.sim, self.first, self.n = sim, first, n
        self.batch = mujoco.batch.Batch(sim.model, n, 1)
        self._warnings_seen = np.zeros((n, mujoco.mjtWarning.mjNWARNING.value), dtype=np.int64)
        self.step_count = 0

    def load(self) -> None:
        """The backend's state rows of this lane's episodes into the lane."""
        rows = slice(self.first, self.first + self.n)
        for name in STATE_FIELDS:
            self.batch.bind(name)[:] = self.sim._batch.bind(name)[rows]
        self._warnings_seen[:] = mujoco_checks.warning_counts(self.batch.warning)
        self.step_count = self.sim.step_count

    def store(self) -> None:
        """The lane's state rows back into the backend."""
        rows = slice(self.first, self.first + self.n)
        for name in STATE_FIELDS:
            self.sim._batch.bind(name)[rows] = self.batch.bind(name)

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
        """`scenario.substeps` physics steps of the lane's episodes, nothing else."""
        self.batch.step(nstep=self.sim._substeps)

    def step_written(self, flagged: Callable[[float], bool] | None = None) -> None:
        """`MujocoBackend.step_written` for the lane: physics on the commands already written
        into its arrays, the checks (only when an episode is flagged, as there) and the lane's step
        count. Raises `LaneFailure`, which names the backend's episode."""
        sim, step = self.sim, self.step_count
        try:
            self.step_physics()
        except mujoco.batch.SimulationError as err:
            ids = np.asarray(err.ids) + self.first  # as the whole batch names them
            whole = mujoco.batch.SimulationError(ids, self.batch.error(int(err.ids[0])),
                                                 sim.n_episodes)  # fmt: skip
            message = f"MuJoCo error at step {step}: {whole}"
            raise LaneFailure(step, -1, int(ids[0]), message) from err
        clock = sim._clock(step)
        if flagged is None or flagged(clock):
            found = mujoco_checks.physics_failure(self.bound_arrays(), clock,
                                    lambda e: sim._where(self.first + e, step))  # fmt: skip
            if found is not None:
                raise LaneFailure(step, found[0], self.first + found[1], found[2])
            if flagged is not None:  # the kernel's flag and the checks test the same things
                raise RuntimeError(
                    f"an episode was flagged at control step {step} but passes "
                    "every check: the kernel's checks and the host's disagree"
                )
        self.step_count += 1


LANES_PER_THREAD = 2  # lanes per thread: a thread slowed by another job takes fewer steps
