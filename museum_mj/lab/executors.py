"""Where a sweep's batches run: `--executor local` (the default) or `--executor ray`.

local: `museum_mj.lab.sweep.execute`, batches of thread-pool backends in the sweep's process
(mujoco: one `mujoco.batch.Batch` on every core) and the others (the kinematic twin) in one
worker process per core; where a batch runs follows its backend's `Capabilities.threads`
(`museum_mj.sim.backend_table`), never its name.

ray: `RayExecutor`, every batch a Ray task, on an existing cluster (`--address`, e.g. `auto`
for the cluster this machine belongs to, or `ray://HEAD:10001`; without it the cluster that
`RAY_ADDRESS` names, as inside `ray job submit`) or else on a local Ray instance that the
sweep starts and stops. A batch of a one-thread backend (the kinematic twin) is a task of 1
CPU; a batch of a thread-pool backend (mujoco) is a task of 2 CPUs (fewer on smaller nodes)
that steps its batch (a `mujoco.batch.Batch`) on that many threads, so Ray's CPU count bounds
the threads in use (the batch's thread count does not change its rows: each episode is
stepped alone). Each task carries the sweep's table of backends (a user's registrations too),
whose modules the workers import as they import user policies.
Every task runs `museum_mj.lab.tasks.run_task`, the function the local executor runs, on the
same `Task`, so rows, seeding and fingerprints are the same; planning, resume, the folder
lock and appending rows stay in the sweep's process. Rows are appended as each task ends, in
the order tasks end. Each task is named after its batch (mode, variant/scenario/group,
backend, seeds), so that the dashboard and `ray list tasks` say what runs.

A failed task (a diverged simulation, a bad user policy), Ctrl-C and SIGTERM (`kill`, `ray
job stop`) cancel every task still queued or running (`ray.cancel(force=True)`) before the
sweep stops as it does locally (one line, exit 130 or 143); the rows already appended are
kept, and a rerun resumes. A local instance dies with the sweep, even by SIGKILL: Ray's
kernel fate-sharing stops its gcs, raylet and dashboard, and a reaper process
(`museum_mj.lab.ray_reaper`, Linux) kills the rest (the dashboard and runtime-env agents,
workers), which carry its token in their environment. Workers must run the same museum_mj
version (checked on every row) and import user policies (`package.module:Class`)
themselves: on an existing cluster, install them there or ship them in the job's
`--working-dir`.

Ray is an optional dependency: `pip install '.[ray]'` in a checkout (or `pip install
'ray[default]'`: the dashboard and Jobs CLI come with `[default]`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import sys
import uuid
from collections.abc import Callable
from types import ModuleType
from typing import Any

from museum_mj.lab import ray_reaper
from museum_mj.lab.cli import ExecutorFailed, UsageError
from museum_mj.lab.ray_reaper import OWNER_VARIABLE, REAP_S
from museum_mj.sim import backend_table

RAY_INSTALL = "pip install '.[ray]' in a museum_mj checkout, or pip install 'ray[default]'"
POOL_TASK_CPUS = 2  # CPUs (and threads) of one thread-pool batch; mujoco 2 threads: 1.94x of 1
WAIT_S = 0.5  # s between looks at the running tasks, so that Ctrl-C is seen at once
LOCAL_OBJECT_STORE = 256 * 1024**2  # bytes, of a local Ray instance's object store


def import_ray() -> ModuleType:
    """The `ray` module, or UsageError (one line) saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UsageError(f"--executor ray: Ray is not installed; {RAY_INSTALL}") from None
    return ray


def run_ray_task(task: Any, nthread: int | None, found: Any = None) -> list[dict[str, Any]]:
    """What one Ray task runs: `museum_mj.lab.tasks.run_task` with `nthread` threads of a
    thread-pool backend, knowing the sweep's backends and metrics (`found`:
    `museum_mj.lab.tasks.registrations()`)."""
    from museum_mj.lab.tasks import adopt, run_task

    adopt(found)
    return run_task(task, nthread=nthread)


def task_name(task: Any) -> str:
    """What the dashboard calls a task: e.g. "learning default/1t2r/homogeneous mujoco seeds
    0-99" (seeds as ranges: a resumed batch may have gaps)."""
    c = task.configuration
    return (
        f"{task.mode} {c.variant}/{c.scenario.name}/{c.scenario.group} {task.backend} "
        f"seeds {_ranges(task.seeds)}"
    )


def _ranges(seeds: tuple[int, ...]) -> str:
    parts: list[str] = []
    start = prev = None
    for s in [*seeds, None]:
        if start is not None and s == prev + 1:
            prev = s
            continue
        if start is not None:
            parts.append(str(start) if start == prev else f"{start}-{prev}")
        start = prev = s
    text = ",".join(parts)
    return text if len(text) <= 60 else f"{text[:57]}..."


class RayExecutor:
    """Runs a sweep's batches as Ray tasks; called as `executor(tasks, on_rows, workers)`.

    Args:
        address: an existing cluster's address (anything `ray.init(address=...)` takes);
            None: the cluster `RAY_ADDRESS` names (as inside `ray job submit`), else a
            private local instance on this machine's cores for the sweep.
    Raises:
        UsageError: Ray is not installed (at construction, before anything runs).
    """

    def __init__(self, address: str | None = None):
        self.ray = import_ray()
        self.address = address
        self._connected = False
        self._reaper: subprocess.Popen[bytes] | None = None

    def __call__(
        self,
        tasks: list[Any],
        on_rows: Callable[[list[dict[str, Any]]], None],
        workers: int | None = None,
    ) -> None:
        """Run `tasks`; `on_rows` receives each task's rows as it ends.

        Args:
            workers: at most this many tasks queued or running at once (None: all of them;
                Ray runs as many as the cluster's CPUs allow).
        Raises:
            whatever a task raised (SimulationDiverged, ConfigError), as raised there;
            ExecutorFailed for Ray's own failures; UsageError for a cluster it cannot reach;
            whatever the sweep's SIGTERM and SIGINT handlers raise (also inside Ray's calls).
        """
        if not tasks:
            return
        ray = self.ray
        self._connect()
        threads = self._pool_threads()
        from museum_mj.lab.tasks import registrations

        table = registrations()
        remote = ray.remote(run_ray_task)
        queue = list(reversed(tasks))
        running: dict[Any, Any] = {}
        limit = workers or len(tasks)
        try:
            while queue or running:
                while queue and len(running) < limit:
                    task = queue.pop()
                    pooled = backend_table.capabilities(task.backend).threads == "pool"
                    options = remote.options(
                        num_cpus=threads if pooled else 1, name=task_name(task)
                    )
                    running[options.remote(task, threads if pooled else 1, table)] = task
                done, _ = ray.wait(list(running), num_returns=1, timeout=WAIT_S)
                for ref in done:
                    del running[ref]
                    on_rows(self._rows(ref))
        except BaseException as err:
            for ref in running:
                with contextlib.suppress(Exception):  # best effort: Ray may be going down
                    ray.cancel(ref, force=True)
            raised = _raised_by_handler(err)
            if raised is not None:
                raise raised from None
            raise

    def close(self) -> None:
        """Disconnect; a local instance the executor started is stopped, and what is left of
        it killed (waits at most REAP_S)."""
        if self._connected:
            self.ray.shutdown()
            self._connected = False
        if self._reaper is not None:
            reaper, self._reaper = self._reaper, None
            with contextlib.suppress(OSError):
                reaper.stdin.close()  # type: ignore[union-attr]  # EOF: reap now
            with contextlib.suppress(subprocess.TimeoutExpired):
                reaper.wait(timeout=REAP_S + 1)

    def _target(self) -> tuple[str | None, str]:
        """The cluster to connect to and where it was named, or (None, "") for a local one."""
        if self.address is not None:
            return self.address, "--address"
        if os.environ.get("RAY_ADDRESS"):  # set by `ray job submit` for the job's driver
            return os.environ["RAY_ADDRESS"], "RAY_ADDRESS"
        return None, ""

    def _connect(self) -> None:
        if self._connected:
            return
        ray = self.ray
        address, source = self._target()
        handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        options: dict[str, Any] = {
            "include_dashboard": False,
            "logging_level": logging.WARNING,
            "log_to_driver": False,
        }
        owner = os.environ.get(OWNER_VARIABLE)
        terminated = False
        try:
            if address is None:
                self._start_reaper()
                # Rows are small: a small object store keeps a local instance from reserving
                # a third of the machine's memory (several at once ran a 24 GB machine out).
                context = ray.init(
                    address="local", object_store_memory=LOCAL_OBJECT_STORE, **options
                )
                self._tell_reaper(getattr(context, "address_info", {}).get("session_dir"))
            else:
                ray.init(address=address, **options)
        except SystemExit:  # SIGTERM during ray.init: Ray's own handler called sys.exit
            terminated = True
        except Exception as err:  # whatever Ray raises, one line for the user
            reason = " ".join(f"{type(err).__name__}: {err}".split())[:300]
            if address is not None:
                message = f"{source}: cannot connect to Ray at {address}: {reason}"
                raise UsageError(message) from None
            raise ExecutorFailed(f"Ray: could not start a local instance: {reason}") from None
        finally:
            _restore(OWNER_VARIABLE, owner)
            for s, handler in handlers.items():  # ray.init replaces the sweep's handlers
                signal.signal(s, handler)
        if terminated:  # deliver it again, to the sweep's handler this time
            signal.raise_signal(signal.SIGTERM)
            raise ExecutorFailed("Ray: terminated while starting")  # the handler ignored it
        self._connected = True

    def _start_reaper(self) -> None:
        """Start the process that kills this sweep's Ray processes once the sweep ends or
        dies, and mark the environment they inherit (from ray.init) with its token."""
        if not os.path.isdir("/proc"):  # the reaper reads /proc (Linux): without it, Ray's own
            return  # fate-sharing stops gcs, raylet and workers, not the agents
        token = f"{os.getpid()}-{uuid.uuid4().hex}"
        self._reaper = subprocess.Popen(
            [sys.executable, ray_reaper.__file__, token],  # by path: no import path needed
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            start_new_session=True,  # no Ctrl-C or terminal hangup of the sweep's group
        )
        os.environ[OWNER_VARIABLE] = token

    def _tell_reaper(self, session_dir: str | None) -> None:
        """Give the reaper the local instance's session folder, where Ray's processes write."""
        if self._reaper is not None and self._reaper.stdin is not None and session_dir:
            with contextlib.suppress(OSError):
                self._reaper.stdin.write(f"{session_dir}\n".encode())
                self._reaper.stdin.flush()

    def _pool_threads(self) -> int:
        """CPUs of one thread-pool task: POOL_TASK_CPUS, or the largest node's CPUs if fewer."""
        nodes = [n for n in self.ray.nodes() if n.get("Alive")]
        largest = max((n.get("Resources", {}).get("CPU", 0) for n in nodes), default=0)
        return max(1, min(POOL_TASK_CPUS, int(largest)))

    def _rows(self, ref: Any) -> list[dict[str, Any]]:
        from museum_mj import __version__

        ray = self.ray
        try:
            rows = ray.get(ref)
        except ray.exceptions.RayTaskError as err:
            cause = getattr(err, "cause", None)
            if isinstance(cause, Exception):
                raise cause from None
            raise ExecutorFailed(f"Ray task failed: {_one_line(err)}") from None
        except ray.exceptions.RayError as err:
            raise ExecutorFailed(f"Ray: {_one_line(err)}") from None
        versions = {row.get("version") for row in rows} - {__version__}
        if versions:
            raise ExecutorFailed(
                f"Ray workers run museum_mj {sorted(map(str, versions))[0]}, this sweep "
                f"{__version__}: install the same version on the cluster"
            )
        return rows


def _raised_by_handler(err: BaseException) -> BaseException | None:
    """What a signal handler raised inside Ray's compiled code, which Ray's call then turns
    into a SystemError ("returned a result with an exception set") caused by it; else None."""
    cause = err.__cause__ or err.__context__
    if isinstance(err, SystemError) and cause is not None and not isinstance(cause, SystemError):
        return cause
    return None


def _restore(name: str, value: str | None) -> None:
    if value is None:
        os.environ.pop(name, None)
    else:
        os.environ[name] = value


def _one_line(err: BaseException) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    return lines[-1][:300] if lines else type(err).__name__
