"""A batch's episodes in contiguous shares, one per host thread, each thread launching a
kernel on its own share.

Warp's CPU kernels run on the thread that launches them, one episode after another, and the
native call releases the GIL: T threads each launching a kernel over 1/T of the episodes run
it T times as fast, on T cores. Every engine kernel takes the first episode of its launch
(`e0`), so share i is a launch of dim `stop - start` from `start`. The episodes are
independent, so the results do not depend on the number of shares.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from types import TracebackType
from typing import Any

from museum_mj.engine._warp import wp
from museum_mj.engine.arrays import DEVICE
from museum_mj.sim.errors import ConfigError

THREADS_VARIABLE = "MUSEUM_MJ_KERNEL_THREADS"  # the default of `kernel_threads`, if set
# episodes per share, at least, when the threads are not asked for: handing a launch to
# another thread costs ~30 us, the kernels ~1-2 us per episode-step
MIN_SHARE = 16


def kernel_threads(n_episodes: int, threads: int | None = None) -> int:
    """Host threads running the compiled engine's kernels on `n_episodes`: `threads`, else the
    variable `MUSEUM_MJ_KERNEL_THREADS`, else one per core this process may use but at most
    one per `MIN_SHARE` episodes; always at most one per episode. The episodes' results do
    not depend on it.

    Raises:
        ConfigError: a count or a variable that is not a positive integer.
    """
    if threads is None:
        chosen = os.environ.get(THREADS_VARIABLE)
        if chosen is None:
            cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
                os.cpu_count() or 1)  # fmt: skip
            threads = max(1, min(cores, n_episodes // MIN_SHARE))
        elif not chosen.strip().isdigit() or int(chosen) < 1:
            raise ConfigError(f"{THREADS_VARIABLE}: need a positive integer, got {chosen!r}")
        else:
            threads = int(chosen)
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ConfigError(f"threads: need a positive integer, got {threads!r}")
    return min(threads, max(1, n_episodes))


class Shares:
    """`threads` contiguous shares of `n_episodes` and the threads that launch on them (this
    thread runs the first share; a pool of threads - 1 the others). Use as a context."""

    def __init__(self, n_episodes: int, threads: int):
        self.bounds = [
            (n_episodes * i // threads, n_episodes * (i + 1) // threads) for i in range(threads)
        ]
        self._pool = ThreadPoolExecutor(max(1, threads - 1))  # no thread starts before a submit

    def record(self, kernel: Any, inputs: Callable[[int], Sequence[Any]]) -> list[Any]:
        """One recorded launch of `kernel` per share, its inputs `inputs(start)` for the share
        from episode `start` on (each with that first episode, `e0`, among them)."""
        return [
            wp.launch(kernel, dim=stop - start, inputs=list(inputs(start)), device=DEVICE,
                      record_cmd=True)
            for start, stop in self.bounds
        ]  # fmt: skip

    def launch(self, launches: Sequence[Any]) -> None:
        """Every share's launch at once; returns when all have ended."""
        others = [self._pool.submit(launch.launch) for launch in launches[1:]]
        launches[0].launch()
        for other in others:
            other.result()

    def __enter__(self) -> Shares:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._pool.shutdown(wait=True)
