"""The lanes' scheduler (`museum_mj.sim.lanes`), on stand-in steps: every lane's steps run
once and in order, the lane furthest behind goes first, and a failure stops them as one batch
would."""

from __future__ import annotations

import threading

import pytest

from museum_mj.sim.lanes import LaneFailure, lane_bounds, step_lanes


def test_every_step_of_every_lane_runs_once_in_order_on_any_threads() -> None:
    for n_lanes, threads in ((1, 1), (4, 1), (5, 2), (7, 3), (2, 4)):
        ran: list[tuple[int, int]] = []
        lock = threading.Lock()

        def step(i: int, t: int, ran: list = ran, lock: threading.Lock = lock) -> None:
            with lock:
                ran.append((i, t))

        step_lanes(n_lanes, threads, 6, step)
        assert sorted(ran) == [(i, t) for i in range(n_lanes) for t in range(6)]
        for i in range(n_lanes):
            assert [t for j, t in ran if j == i] == list(range(6))  # each lane in order
        if threads == 1:  # one thread takes the lane furthest behind: step by step
            assert ran == sorted(ran, key=lambda it: (it[1], it[0]))


@pytest.mark.parametrize("threads", [1, 2])
def test_the_earliest_failure_is_raised_and_no_lane_steps_past_it(threads: int) -> None:
    ran: list[tuple[int, int]] = []
    lock = threading.Lock()

    def step(i: int, t: int) -> None:
        with lock:
            ran.append((i, t))
        if (i, t) == (2, 5):
            raise LaneFailure(5, 0, 2, "lane 2 at step 5")
        if (i, t) == (1, 3):
            raise LaneFailure(3, 1, 1, "lane 1 at step 3")

    with pytest.raises(LaneFailure, match="lane 1 at step 3"):
        step_lanes(3, threads, 20, step)
    assert max(t for _, t in ran) <= (3 if threads == 1 else 5)  # one held lane may run on
    assert {i for i, t in ran if t == 3} == {0, 1, 2}  # the lanes behind reach the step


def test_lanes_of_blocks_stop_at_the_failing_block_and_raise_the_earliest_step() -> None:
    """Lanes stepping blocks of control steps: a failure names its control step (`step`) and
    its block (`lane_step`); the lanes behind run on to that block and none past it, and the
    earliest control step wins, in whichever block order the lanes found them."""
    ran: list[tuple[int, int]] = []

    def step(i: int, b: int) -> None:
        ran.append((i, b))
        if (i, b) == (0, 2):  # control step 1100, in block 2 (blocks of 512)
            raise LaneFailure(1100, 0, 0, "lane 0 at step 1100", lane_step=2)
        if (i, b) == (1, 2):  # found later, an earlier step of the same block
            raise LaneFailure(1050, 1, 5, "lane 1 at step 1050", lane_step=2)

    with pytest.raises(LaneFailure, match="lane 1 at step 1050"):
        step_lanes(3, 1, 10, step)
    assert (2, 2) in ran  # lane 2 reached the failing block
    assert max(b for _, b in ran) == 2  # and no lane went past it


def test_any_other_error_stops_every_lane_and_is_raised() -> None:
    ran: list[int] = []

    def step(i: int, t: int) -> None:
        ran.append(t)
        if (i, t) == (0, 2):
            raise KeyError("a bug")

    with pytest.raises(KeyError, match="a bug"):
        step_lanes(3, 1, 100, step)
    assert max(ran) == 2


def test_lane_bounds_cover_the_batch_in_contiguous_near_equal_lanes() -> None:
    for n, k in ((100, 4), (7, 8), (7, 3), (1, 1), (10, 0)):
        bounds = lane_bounds(n, k)
        assert bounds[0][0] == 0 and sum(size for _, size in bounds) == n
        assert all(a + size == b for (a, size), (b, _) in zip(bounds, bounds[1:], strict=False))
        assert len(bounds) == max(1, min(k, n))
        assert max(s for _, s in bounds) - min(s for _, s in bounds) <= 1
