"""MuJoCo's state rows, how a step's commands go into them, and the checks, shared by a whole
batch (`mujoco.MujocoBackend`) and its lanes (`mujoco_lanes.Lane`).

After each control step an episode fails when, in this order:

- one of MuJoCo's warning counters (how many times it raised that warning, not the info of
  the last one: `warning_counts`) rose above its value at reset; MuJoCo answers a bad
  position, velocity or acceleration by resetting that simulation and counting the warning;
- a qpos or qvel (the robots' free joints and wheels) is not finite: a NaN or an infinity in
  the state is never a result;
- the simulation time is not the control steps taken times `control_dt`: a simulation reset
  without a warning (its clock back to zero, then stepping on) is betrayed by its clock.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

# MjData fields of mjSTATE_INTEGRATION: the state rows of a mujoco.batch.Batch, everything a
# non-persistent batch carries from one call to the next (`museum_mj.env_checks` copies them)
STATE_FIELDS = (
    "time", "qpos", "qvel", "act", "history", "qacc_warmstart", "ctrl", "qfrc_applied",
    "xfrc_applied", "eq_active", "mocap_pos", "mocap_quat", "userdata", "plugin_state", "plastic",
)  # fmt: skip


# A batch's warning array is (E, mjNWARNING, 2), mjWarningStat's fields in order: lastinfo
# (the info of the last warning, such as a DOF's index), then number (how many were raised)
WARNING_COUNT = 1


def warning_counts(warning: np.ndarray) -> np.ndarray:
    """The (E, mjNWARNING) view of how many times each warning was raised, of a batch's
    warning array (E, mjNWARNING, 2)."""
    return warning[..., WARNING_COUNT]


def physics_failure(
    bound: dict[str, Any], clock: float, where: Callable[[int], str]
) -> tuple[int, int, str] | None:
    """The first check of the module docstring that the episodes of `bound` (the arrays of
    `MujocoBackend.bound_arrays`) fail after a step, at `clock` s, as (kind, episode, message):
    kind 0 a warning counter rose, 1 a qpos or qvel is not finite, 2 the clock is off; the
    episode is the lowest failing one of that kind, `where(episode)` names it in the message.
    None when all pass."""
    risen = bound["warnings"] > bound["warnings_seen"]
    if risen.any():
        episode, kind = map(int, np.argwhere(risen)[0])
        return 0, episode, f"{mujoco.mjtWarning(kind).name} in {where(episode)}"
    qpos, qvel = bound["qpos"], bound["qvel"]
    finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
    if not finite.all():
        episode = int(np.argmin(finite))
        return 1, episode, f"non-finite robot pose or velocity (qpos/qvel) in {where(episode)}"
    time = bound["time"]
    behind = np.abs(time - clock) > bound["clock_tolerance"]
    if behind.any():
        episode = int(np.argmax(behind))
        message = (f"MuJoCo reset the simulation (time {time[episode]:.3f} s instead of "
                   f"{clock:.3f} s) in {where(episode)}")  # fmt: skip
        return 2, episode, message
    return None


def write_targets(mocap: np.ndarray, index: Any, target_positions: np.ndarray) -> None:
    """(E, M, 2) target positions, m, into their mocap bodies of mocap (E, nmocap, 3), on the
    floor; index: the `sim.world.WorldIndex` of the model."""
    mocap[:, index.target_mocap, :2] = target_positions
    mocap[:, index.target_mocap, 2] = 0.0


def write_commands(ctrl: np.ndarray, mocap: np.ndarray, index: Any, wheel_speeds: np.ndarray,
                   target_positions: np.ndarray) -> None:  # fmt: skip
    """One control step's commands into MuJoCo's arrays: wheel speeds (E, R, 2) rad/s,
    already saturated, into the motors' ctrl (E, nu), target positions (E, M, 2) m into
    their mocap bodies (`write_targets`)."""
    ctrl[:, index.wheel_ctrl] = wheel_speeds
    write_targets(mocap, index, target_positions)
