"""When a pair of robots on one target comes apart (issue 15's encounter events), as pure
functions of what the range sensor saw at each control step.

An encounter has two robots (slots 0 and 1) that start inside the sensing range of one
target. Two separation events, each with its first step and the robot that left:

- "target": one robot loses the target. The first step at which robot 0 or robot 1 does not
  see it; the robot that left is the one that no longer sees it (both at once: -1, the
  target outran the pair rather than one robot leaving it).
- "robots": the robots lose each other. The first step at which they are out of each
  other's range (sensing is mutual: `museum_mj.sim.sensing`). The robot that left is the one
  that no longer sees the target at that step; if both or neither see it, the one farther
  from the target when distances are given, else -1.

Times count joint control steps from the start: an event seen after the k-th step has time
k (k steps at risk); an encounter without the event is censored at the number of steps
recorded, which is what `museum_mj.lab.hazards` takes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from museum_mj.sim.scenario import Scenario
from museum_mj.sim.sensing import sense

BOTH = -1  # both robots at once, or no way to tell which left
NONE = -2  # no event before the cap (censored)


@dataclass(frozen=True)
class Separation:
    """One event kind over E encounters: time (E,) int joint steps to the event, or the steps
    recorded if censored; observed (E,) bool; leaver (E,) int: robot 0 or 1, BOTH or NONE."""

    time: np.ndarray
    observed: np.ndarray
    leaver: np.ndarray


def _first(lost: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """lost (T, E) bool -> (time: first True's step index + 1, or T if none; observed; the
    step index to read the leaver at)."""
    observed = lost.any(axis=0)
    at = lost.argmax(axis=0)
    return np.where(observed, at + 1, lost.shape[0]), observed, at


def _check(target_seen: np.ndarray, robot_seen: np.ndarray, target: int) -> None:
    if target_seen.ndim != 4 or robot_seen.ndim != 4:
        raise ValueError(
            f"target_seen must be (T, E, R, M) and robot_seen (T, E, R, R), got "
            f"{target_seen.shape} and {robot_seen.shape}"
        )
    steps, episodes, robots, targets = target_seen.shape
    if robots != 2 or robot_seen.shape != (steps, episodes, 2, 2):
        raise ValueError(
            f"an encounter has 2 robots: target_seen {target_seen.shape}, "
            f"robot_seen {robot_seen.shape}"
        )
    if steps == 0:
        raise ValueError("no steps recorded")
    if not 0 <= target < targets:
        raise ValueError(f"target {target} out of range for {targets} targets")


def target_lost(target_seen: np.ndarray, robot_seen: np.ndarray, target: int = 0) -> Separation:
    """ "One robot loses the target" from target_seen (T, E, 2, M), robot_seen (T, E, 2, 2)."""
    seen = np.asarray(target_seen, dtype=bool)
    _check(seen, np.asarray(robot_seen), target)
    seen = seen[:, :, :, target]  # (T, E, 2)
    time, observed, at = _first(~seen.all(axis=-1))
    still = seen[at, np.arange(seen.shape[1])]  # (E, 2) at the event step
    leaver = np.where(still[:, 0], 1, np.where(still[:, 1], 0, BOTH))
    return Separation(time, observed, np.where(observed, leaver, NONE))


def robots_lost(
    target_seen: np.ndarray,
    robot_seen: np.ndarray,
    target: int = 0,
    target_distance: np.ndarray | None = None,
) -> Separation:
    """ "The robots lose each other"; target_distance (T, E, 2) m breaks ties of the leaver."""
    seen = np.asarray(target_seen, dtype=bool)
    each_other = np.asarray(robot_seen, dtype=bool)
    _check(seen, each_other, target)
    time, observed, at = _first(~(each_other[:, :, 0, 1] | each_other[:, :, 1, 0]))
    rows = np.arange(seen.shape[1])
    still = seen[at, rows, :, target]  # (E, 2)
    leaver = np.where(still[:, 0] & ~still[:, 1], 1, np.where(still[:, 1] & ~still[:, 0], 0, BOTH))
    if target_distance is not None:
        d = np.asarray(target_distance, dtype=float)
        if d.shape != seen.shape[:3]:
            raise ValueError(f"target_distance must be (T, E, 2) = {seen.shape[:3]}, got {d.shape}")
        far = np.where(
            d[at, rows, 0] > d[at, rows, 1], 0, np.where(d[at, rows, 1] > d[at, rows, 0], 1, BOTH)
        )
        leaver = np.where(leaver == BOTH, far, leaver)
    return Separation(time, observed, np.where(observed, leaver, NONE))


def from_views(views: Sequence, sc: Scenario, target: int = 0) -> dict[str, Separation]:
    """Both events from a run's `museum_mj.outcome.StepView`s (one per control step, from the
    first step on): sensing redone on each view's poses with the scenario's range."""
    if not views:
        raise ValueError("no steps recorded")
    readings = [sense(v.robot_poses, v.target_positions, sc) for v in views]
    target_seen = np.stack([r.target_seen for r in readings])
    robot_seen = np.stack([r.robot_seen for r in readings])
    _check(target_seen, robot_seen, target)
    distance = np.stack(
        [
            np.hypot(
                *(v.target_positions[:, None, target, :] - v.robot_poses[:, :, :2]).transpose(
                    2, 0, 1
                )
            )
            for v in views
        ]
    )  # (T, E, 2)
    return {
        "target": target_lost(target_seen, robot_seen, target),
        "robots": robots_lost(target_seen, robot_seen, target, distance),
    }


def leaver_rank(leaver: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Which weight left: "low", "high", "equal" (the two weights equal), "both" or "none";
    leaver (E,) from a `Separation`, weights (E, 2) the robots' fixed weights."""
    w = np.asarray(weights, dtype=float)
    who = np.asarray(leaver)
    if w.shape != (len(who), 2):
        raise ValueError(f"weights must be (E, 2) = ({len(who)}, 2), got {w.shape}")
    mine = w[np.arange(len(who)), np.clip(who, 0, 1)]
    other = w[np.arange(len(who)), 1 - np.clip(who, 0, 1)]
    rank = np.where(mine < other, "low", np.where(mine > other, "high", "equal"))
    return np.where(who == BOTH, "both", np.where(who == NONE, "none", rank))
