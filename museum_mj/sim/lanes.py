"""Lanes: contiguous shares of a batch's episodes that host threads step with no barrier
between them (`step_lanes`), and the failure of one lane's episode (`LaneFailure`).

Each thread takes the lane furthest behind that no other thread holds and runs its next
step, so the lanes advance together, a core that another job slows takes fewer steps, and no
core waits at the end of a step for the slowest share. The compiled engine runs MuJoCo and
the kinematic twin in lanes, a lane's step being its next block of draws and one launch for
that block of control steps (`museum_mj.engine.lanes`: the lane's physics and controllers;
`museum_mj.engine.episodes`: the twin's kernel). An episode belongs to one lane, and its
steps run in order, so the results do not depend on the lanes or the threads.
"""

from __future__ import annotations

import heapq
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from museum_mj.sim.errors import SimulationDiverged


class LaneFailure(SimulationDiverged):
    """A lane's episode failed a check: at control step `step`, of check `kind` (-1 MuJoCo's
    own error, else `mujoco_checks.physics_failure`'s), for the batch's episode `episode`, in
    the lane's step `lane_step` of `step_lanes` (the control step itself, by default; a
    block's index for lanes that step a block of control steps at a time). The lanes'
    failures order as one batch's checks would have found them first (`first_failure`)."""

    def __init__(self, step: int, kind: int, episode: int, message: str,
                 lane_step: int | None = None):  # fmt: skip
        super().__init__(message)
        self.step, self.kind, self.episode = step, kind, episode
        self.lane_step = step if lane_step is None else lane_step


def first_failure(failures: list[LaneFailure]) -> LaneFailure:
    """The failure one batch would have raised: the earliest step, then the check one batch
    makes first, then the lowest episode."""
    return min(failures, key=lambda f: (f.step, f.kind, f.episode))


def step_lanes(n_lanes: int, threads: int, steps: int, step: Callable[[int, int], None]) -> None:
    """Steps 0 .. steps - 1 of each of `n_lanes` lanes, `step(i, t)` running step t of lane
    i, on `threads` threads (this one and a pool): each thread takes the lane furthest behind
    that is ready (not held by another thread) and runs its next step, so the lanes advance
    together and a thread slowed by another job takes fewer steps; no barrier but the end.

    A step that raises `LaneFailure` stops its lane; the lanes behind it run on to that step
    (its `lane_step`), none takes a step past it (a lane that ran ahead while the failing one
    was held stays where it is); then the failure one batch would have raised is raised
    (`first_failure`).
    Any other exception stops every lane after its current step and is raised.
    """
    failures: list[LaneFailure] = []
    limit = steps  # no lane steps past the earliest failure seen
    ready = [(0, i) for i in range(n_lanes)]  # (next step, lane): a heap
    held = 0  # lanes a thread is stepping
    turn = threading.Condition()

    def work() -> None:
        nonlocal limit, held
        while True:
            with turn:
                while not ready and held:  # every lane held: one comes back
                    turn.wait()
                if not ready:
                    return
                t, i = heapq.heappop(ready)
                if t > limit:  # past the earliest failure (queued before it, or after)
                    continue
                held += 1
            failed = None
            try:
                step(i, t)
            except LaneFailure as failure:
                failed = failure
            except BaseException:  # anything else stops every lane, then is raised
                with turn:
                    held -= 1
                    limit = -1
                    ready.clear()
                    turn.notify_all()
                raise
            with turn:
                held -= 1
                if failed is not None:
                    failures.append(failed)
                    limit = min(limit, failed.lane_step)
                elif t + 1 < steps:
                    heapq.heappush(ready, (t + 1, i))
                turn.notify_all()

    with ThreadPoolExecutor(max(1, threads - 1)) as pool:
        others = [pool.submit(work) for _ in range(threads - 1)]
        work()
        for other in others:
            other.result()
    if failures:
        raise first_failure(failures)


def lane_bounds(n_episodes: int, k: int) -> list[tuple[int, int]]:
    """(first, n) of k contiguous lanes over n_episodes, sizes differing by at most one."""
    k = max(1, min(k, n_episodes))
    edges = np.linspace(0, n_episodes, k + 1).round().astype(int)
    return [(int(a), int(b - a)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
