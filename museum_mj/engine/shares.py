"""A batch's episodes in contiguous shares, one per host thread, each thread launching a
kernel on its own share.

Warp's CPU kernels run on the thread that launches them, one episode after another, and the
native call releases the GIL: T threads each launching a kernel over 1/T of the episodes run
it up to T times as fast, on T cores. Every engine kernel takes the first episode of its
launch (`e0`), so share i is a launch of dim `stop - start` from `start`. The episodes are
independent, so the results do not depend on the number of shares or threads. (The twin's
blocks run in lanes instead, `museum_mj.sim.lanes`; these shares serve the launches made
every step, and `kernel_threads` chooses the threads of both.)
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from types import TracebackType
from typing import Any

from museum_mj.engine._warp import wp
from museum_mj.engine.arrays import DEVICE
from museum_mj.sim.errors import ConfigError
from museum_mj.sim.lanes import lane_bounds

THREADS_VARIABLE = "MUSEUM_MJ_KERNEL_THREADS"  # the default of `kernel_threads`, if set
# episodes per share, at least, when the threads are not asked for: handing a launch to
# another thread costs ~30 us, the kernels ~1-2 us per episode-step
MIN_SHARE = 16


def kernel_threads(n_episodes: int, threads: int | None = None, per_step: bool = False) -> int:
    """Host threads running the compiled engine's kernels on `n_episodes`: `threads`, else the
    variable `MUSEUM_MJ_KERNEL_THREADS`, else one per core this process may use but at most
    one per `MIN_SHARE` episodes, or one for launches made every control step (`per_step`:
    MuJoCo's act and observe, a hooked twin), whose hand-off to another thread each step
    costs what it saves (measured: the same step time on MuJoCo, 10 % slower on the twin
    step by step); always at most one per episode. The results do not depend on it.

    Raises:
        ConfigError: a count or a variable that is not a positive integer.
    """
    if threads is None:
        chosen = os.environ.get(THREADS_VARIABLE)
        if chosen is None:
            cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
                os.cpu_count() or 1)  # fmt: skip
            threads = 1 if per_step else max(1, min(cores, n_episodes // MIN_SHARE))
        elif not chosen.strip().isdigit() or int(chosen) < 1:
            raise ConfigError(f"{THREADS_VARIABLE}: need a positive integer, got {chosen!r}")
        else:
            threads = int(chosen)
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ConfigError(f"threads: need a positive integer, got {threads!r}")
    return min(threads, max(1, n_episodes))


class Shares:
    """Contiguous shares of `n_episodes`, one per thread (`museum_mj.sim.lanes.lane_bounds`),
    and the threads that launch on them: this one and a pool of threads - 1, each taking the
    next share not yet taken until none is left. Use as a context."""

    def __init__(self, n_episodes: int, threads: int):
        self.bounds = [(first, first + n) for first, n in lane_bounds(n_episodes, threads)]
        self.threads = threads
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
        """Every share's launch, on the threads at once; returns when all have ended."""
        queue = iter(launches)  # one share per next(): atomic under the GIL
        others = [self._pool.submit(_drain, queue) for _ in range(self.threads - 1)]
        _drain(queue)
        for other in others:
            other.result()

    def __enter__(self) -> Shares:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._pool.shutdown(wait=True)


def _drain(queue: Any) -> None:
    for launch in queue:
        launch.launch()


def packed(launch: Any) -> Callable[[], None]:
    """A recorded CPU launch whose parameters never change again, as a call with its
    arguments packed once: `wp.Launch.launch` packs every argument (the engine's structs
    among them) into a new ctypes struct at each call, which was the largest share of a
    MuJoCo lane-step's Python (py-spy on the GIL's holders: a sixth of its samples). Here
    each call is the kernel's one native call. Falls back to `launch.launch` where Warp's
    launch does not carry what this needs (another device, an adjoint, CPU blocks, a Warp
    whose `Launch` is laid out otherwise)."""
    params = getattr(launch, "params", None)
    forward = getattr(getattr(launch, "hooks", None), "forward", None)
    device = getattr(launch, "device", None)
    plain = getattr(launch, "adjoint", True) is False and getattr(launch, "block_dim", 2) <= 1
    kernel_args = getattr(getattr(getattr(launch, "kernel", None), "adj", None), "args", None)
    laid_out = (
        params is not None and kernel_args is not None and (len(params) == len(kernel_args) + 1)
    )  # the launch bounds, then one per argument
    if not laid_out or forward is None or device is None or not device.is_cpu or not plain:
        return launch.launch
    fields = [(f"p{i}", type(p)) for i, p in enumerate(params[1:])]
    args = type("PackedArgs", (ctypes.Structure,), {"_fields_": fields})(*params[1:])
    bounds, packed_args = ctypes.byref(params[0]), ctypes.byref(args)

    def run() -> None:
        forward(bounds, packed_args)

    # the launch holds its arrays (the struct only their addresses): both live as long as run
    run.keep = (launch, args)  # type: ignore[attr-defined]
    return run
