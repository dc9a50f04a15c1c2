"""Real physics: the museum compiled to MuJoCo and stepped with `mujoco.batch.Batch`.

Robots move only because their wheel motors (velocity servos, rad/s) turn the wheels on the
floor. Each control step writes the wheel commands and the targets' mocap positions through
bound arrays and runs `scenario.substeps` physics steps of `physics_dt` on a C thread pool
(GIL released). After each control step three checks raise `SimulationDiverged` naming the
episode, its seed and the control step:

- MuJoCo's warning counters are compared with their previous values: any rise (MuJoCo
  answers a bad position, velocity or acceleration by resetting that simulation and counting
  the warning);
- every qpos and qvel (the robots' free joints and wheels) must be finite: a NaN or an
  infinity in the state is never a result;
- the simulation time must be the control steps taken times `control_dt`: a reset without
  a warning is betrayed by the clock.

The compiled engine steps the batch in lanes instead (`lanes`, `mujoco_lanes`): shares of
its episodes on one-thread batches of their own, their state copied in and back, with the
same checks (`mujoco_checks.physics_failure`) and the same messages.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import mujoco
import mujoco.batch
import numpy as np

from museum_mj.sim.backend_table import Capabilities
from museum_mj.sim.backends import mujoco_checks
from museum_mj.sim.backends.base import BatchBackend, SimulationDiverged
from museum_mj.sim.backends.mujoco_cbatch import drop_package_clock
from museum_mj.sim.backends.mujoco_lanes import Lane
from museum_mj.sim.diffdrive import free_joint_tilt, free_joint_to_pose, pose_to_free_joint
from museum_mj.sim.lanes import lane_bounds
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.world import compile_world


def default_threads(n_episodes: int) -> int:
    return max(1, min(n_episodes, os.cpu_count() or 1))


class MujocoBackend(BatchBackend):
    name = "mujoco"
    capabilities = Capabilities(physical=True, threads="pool", chassis_velocity=True)

    def __init__(
        self, scenario: Scenario, seeds: int | Sequence[int] = 0, nthread: int | None = None
    ):
        drop_package_clock()  # MuJoCo's stage timers, which nothing here reads: ~5 % of a step
        self.model, self.index = compile_world(scenario)
        n = len(seeds) if not isinstance(seeds, int | np.integer) else 1
        self._batch = mujoco.batch.Batch(self.model, n, nthread or default_threads(n))
        self._qpos = self._batch.bind("qpos")
        self._qvel = self._batch.bind("qvel")
        self._ctrl = self._batch.bind("ctrl")
        self._mocap = self._batch.bind("mocap_pos")
        self._time = self._batch.bind("time")
        self._warnings = self._batch.warning
        # (R, 7) qpos addresses of each robot's free joint: x y z qw qx qy qz
        self._free = self.index.root_qpos[:, None] + np.arange(7)
        self._warnings_seen = np.zeros(self._warnings.shape[:2], dtype=np.int64)
        self._lanes: list[Lane] = []  # built by `lanes`, kept for the next run
        # the clock's terms, read every step (`_clock`): physics steps per control step, s
        self._substeps, self._physics_dt = scenario.substeps, scenario.physics_dt
        super().__init__(scenario, seeds)

    @property
    def nthread(self) -> int:
        return self._batch.nthread

    @contextmanager
    def lanes(
        self, k: int, wheel_speeds: np.ndarray, target_positions: np.ndarray
    ) -> Iterator[list[Lane]]:
        """The batch as k lanes (`museum_mj.sim.backends.mujoco_lanes`), for a caller that
        steps each lane on a thread of its own; on exit the lanes' state goes back into the
        batch, and wheel_speeds (E, R, 2) rad/s and target_positions (E, M, 2) m (the caller's
        arrays, read at exit: the last commands) become the batch's, its step count the
        lanes' lowest (all equal after a run that did not fail)."""
        bounds = lane_bounds(self.n_episodes, k)
        if [(lane.first, lane.n) for lane in self._lanes] != bounds:
            self._lanes = [Lane(self, first, n) for first, n in bounds]
        for lane in self._lanes:
            lane.load()
        try:
            yield self._lanes
        finally:
            for lane in self._lanes:
                lane.store()
            self.wheel_speeds = wheel_speeds.copy()
            self._target_positions = target_positions.copy()
            self.step_count = min(lane.step_count for lane in self._lanes)

    def _place_robots(self, poses: np.ndarray) -> None:
        self._batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[:, self._free] = pose_to_free_joint(poses)
        self._ctrl[:] = 0.0
        mujoco_checks.write_targets(self._mocap, self.index, self._target_positions)
        self._batch.forward()
        self._warnings_seen[:] = mujoco_checks.warning_counts(self._warnings)

    def write_commands(self, wheel_speeds: np.ndarray, target_positions: np.ndarray) -> None:
        """Write one control step's commands into MuJoCo, as every step does before its
        physics: wheel speeds (E, R, 2) rad/s, already saturated, into the motors' ctrl and
        target positions (E, M, 2) m into their mocap bodies. Changes nothing else (the bench
        replays a pipeline's recorded commands with it and `step_physics`)."""
        mujoco_checks.write_commands(self._ctrl, self._mocap, self.index, wheel_speeds,
                                     target_positions)  # fmt: skip

    def step_physics(self) -> None:
        """`scenario.substeps` physics steps of every episode and nothing else: no checks, no
        step count (raises `mujoco.batch.SimulationError`)."""
        self._batch.step(nstep=self._substeps)

    def _advance(self) -> None:
        self.write_commands(self.wheel_speeds, self._target_positions)
        self._checked_physics()

    def _checked_physics(self, flagged: Callable[[float], bool] | None = None) -> None:
        try:
            self.step_physics()
        except mujoco.batch.SimulationError as err:
            raise SimulationDiverged(f"MuJoCo error at step {self.step_count}: {err}") from err
        if flagged is None or flagged(self._clock()):
            self._check()

    def bound_arrays(self) -> dict[str, np.ndarray]:
        """MuJoCo's arrays of this batch, in place (views, never copies): "qpos" (E, nq),
        "ctrl" (E, nu), "mocap" (E, nmocap, 3), and the addresses in them: "root_qpos" (R,)
        each robot's free joint, "wheel_ctrl" (R, 2) its motors, "target_mocap" (M,). Then
        what the checks read: "qvel" (E, nv), "time" (E,) s, "warnings" (E, mjNWARNING)
        MuJoCo's warning counters and "warnings_seen" (E, mjNWARNING) their values at reset,
        and "clock_tolerance" (s, how far time may be from `_clock`). The compiled engine
        reads and writes them directly (`step_written`)."""
        ix = self.index
        return {"qpos": self._qpos, "ctrl": self._ctrl, "mocap": self._mocap,
                "root_qpos": ix.root_qpos, "wheel_ctrl": ix.wheel_ctrl,
                "target_mocap": ix.target_mocap, "qvel": self._qvel, "time": self._time,
                "warnings": mujoco_checks.warning_counts(self._warnings),
                "warnings_seen": self._warnings_seen,
                "clock_tolerance": self._clock_tolerance}  # fmt: skip

    def step_written(
        self,
        wheel_speeds: np.ndarray,
        target_positions: np.ndarray,
        flagged: Callable[[float], bool] | None = None,
    ) -> None:
        """`step_with` for commands the caller has already written into `bound_arrays()`:
        physics, the checks and the step count. wheel_speeds (E, R, 2) rad/s and target
        positions (E, M, 2) m are what it wrote, kept as the batch's state.

        flagged: None, the host checks every episode (`mujoco_checks.physics_failure`);
        else the caller's own pass over the bound arrays after physics, given the clock every
        episode must show (s), returning whether an episode may fail a check (the compiled
        engine's observe kernel, `museum_mj.engine.step.physics_flag`). The host's checks
        then run only when one is flagged, to name it and raise.
        """
        self.wheel_speeds = wheel_speeds
        self._target_positions = target_positions
        self._checked_physics(flagged)
        self.step_count += 1

    @property
    def _clock_tolerance(self) -> float:
        return 0.5 * self.scenario.physics_dt

    def _clock(self, step: int | None = None) -> float:
        """Every episode's simulation time after the step being taken (by default the
        batch's own, `step_count`), s."""
        step = self.step_count if step is None else step
        return (step + 1) * self._substeps * self._physics_dt

    def _where(self, episode: int, step: int | None = None) -> str:
        """'episode e (seed s) at control step k, t = ... s' for the step being taken (by
        default the batch's own, `step_count`)."""
        step = self.step_count if step is None else step
        t = (step + 1) * self.scenario.control_dt
        seed = self.seeds[episode]
        return f"episode {episode} (seed {seed}) at control step {step}, t = {t:.3f} s"

    def _check(self) -> None:
        """Raise what `mujoco_checks.physics_failure` finds in the whole batch after its step."""
        failure = mujoco_checks.physics_failure(self.bound_arrays(), self._clock(), self._where)
        if failure is not None:
            raise SimulationDiverged(failure[2])

    def robot_poses(self) -> np.ndarray:
        return free_joint_to_pose(self._qpos[:, self._free])

    def robot_tilt(self) -> np.ndarray:
        return free_joint_tilt(self._qpos[:, self._free])

    def chassis_velocity(self) -> np.ndarray:
        """(E, R, 3): forward speed [m/s] and lateral speed [m/s] in the robot frame, yaw rate
        [rad/s] (from the free joint's velocity)."""
        adr = self.index.root_qvel
        v = self._qvel
        yaw = self.robot_poses()[..., 2]
        vx, vy = v[:, adr], v[:, adr + 1]
        c, s = np.cos(yaw), np.sin(yaw)
        return np.stack([c * vx + s * vy, -s * vx + c * vy, v[:, adr + 5]], axis=-1)

    def get_data(self, episode: int = 0, data: mujoco.MjData | None = None) -> mujoco.MjData:
        """One episode's MjData with kinematics computed (for rendering)."""
        data = self._batch.get_data(episode, data)
        mujoco.mj_forward(self.model, data)
        return data
