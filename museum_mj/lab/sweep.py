"""python -m museum_mj.sweep GRID.toml: a grid of episodes, stored append-only, resumable.

    python -m museum_mj.sweep experiments/paper.toml --backend kinematic
    python -m museum_mj.sweep experiments/paper.toml --backend mujoco --episodes 20
    python -m museum_mj.sweep experiments/smoke.toml            # seconds, both backends
    python -m museum_mj.sweep experiments/paper.toml --executor ray [--address auto]  # Ray tasks
    python -m museum_mj.sweep experiments/paper.toml --engine reference  # the NumPy controllers

Every (variant, scenario, group) of the grid (`museum_mj.lab.grid`) runs under every mode and
backend, for the grid's seeds, on one engine: --engine, else the grid's `engine`, else each
mode's default (`museum_mj.episode.resolve_engine`); every row records its engine. Episodes of
one configuration run as batches of at most 100, where the backend's capabilities say
(`museum_mj.sim.backend_table`): a thread-pool backend (mujoco: one `mujoco.batch.Batch` on
every core, GIL released) one batch at a time in this process, the others (the kinematic twin)
in one process per core; with --executor ray, as Ray tasks on a
local instance or an existing cluster (`museum_mj.lab.executors`), with the same rows. Each
episode's row is appended to OUT/results.jsonl as its batch ends, carrying the configuration's
fingerprint, variant, grid name, steps, seed and package version.

Resume and safety: a rerun skips exactly the (fingerprint, mode, backend, engine, seed, steps)
rows already present (rows of the other engine are other episodes, never skipped for); a folder
that holds rows of another grid or of a different configuration under the same name is refused
(exit 2, one line naming what differs); a torn last line is cut off into results.jsonl.torn
first; a lock makes a second concurrent sweep into the same folder exit 2, and a refused sweep
removes the lock and manifest it created; a folder deleted or replaced during the sweep stops
it (exit 1) and is not recreated; Ctrl-C and SIGTERM stop with one line and exit code 130 or
143 (`museum_mj.lab.cli`), and workers never outlive the sweep (they watch their parent and
exit when it dies, even by SIGKILL).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path
from typing import Any

from museum_mj import __version__
from museum_mj.atomic import write_atomic
from museum_mj.episode import ENGINES, resolve_engine
from museum_mj.lab import executors
from museum_mj.lab import grid as grids
from museum_mj.lab.cli import EXIT_STATUS, Parser, UsageError, cli_main, writing
from museum_mj.lab.grid import Configuration, Grid
from museum_mj.lab.store import (
    folder_lock,
    folder_rules,
    inside,
    read_manifest,
    read_rows,
    repair_torn_tail,
    row_key,
)
from museum_mj.lab.sweep_folder import MANIFEST, SweepFolder, forget_created
from museum_mj.lab.tasks import Registrations, Task, adopt, registrations, run_task
from museum_mj.sim import backend_table
from museum_mj.sim.scenario import ConfigError, Scenario


def check_folder(
    rows: list[dict[str, Any]], manifest: dict[str, Any], grid: Grid, configs: list[Configuration]
) -> None:
    """Refuse a folder the rules of results folders refuse (`museum_mj.lab.store.folder_rules`,
    the report's rules: this grid, this version, one row per episode, rows configs.json names)
    or whose rows were made under a different configuration of the same name."""
    folder_rules(
        rows,
        manifest,
        "--out: the folder",
        grid=grid.name,
        version=__version__,
        advice="; choose another --out",
    )
    planned = {c.label: c for c in configs}
    for row in rows:
        c = planned.get((row["variant"], row["scenario"], row["group"]))
        if c is None or row["fingerprint"] == c.fingerprint:
            continue
        old = manifest.get(row["fingerprint"], {}).get("resolved", {})
        diff = grids.differences(old, grids.resolved(c.scenario)) or ["unrecorded parameters"]
        diff.sort(key=lambda line: line.split(":")[0].count("."))  # what others derive from first
        more = f" (and {len(diff) - 3} more)" if len(diff) > 3 else ""
        raise ConfigError(
            f"--out: variant {c.variant!r} {c.scenario.name} {c.scenario.group} was run with "
            f"another configuration: {'; '.join(diff[:3])}{more}; choose another --out"
        )


def plan(
    grid: Grid,
    configs: list[Configuration],
    modes: Iterable[str],
    backends: Iterable[str],
    done: set[tuple[Any, ...]],
) -> list[Task]:
    """The batches still to run, each of at most `BATCH_EPISODES` missing seeds (fewer for a
    backend whose `Capabilities.max_batch` is smaller), on the grid's engine resolved per mode
    (`museum_mj.episode.resolve_engine`).

    done: the `museum_mj.lab.store.row_key` of every row already written."""
    tasks = []
    for c in configs:
        for mode in modes:
            engine = resolve_engine(mode, grid.engine)
            for backend in backends:
                most = backend_table.capabilities(backend).max_batch or grids.BATCH_EPISODES
                size = min(grids.BATCH_EPISODES, most)
                missing = [
                    s
                    for s in grid.seeds
                    if (c.fingerprint, mode, backend, engine, s, c.scenario.steps) not in done
                ]
                for i in range(0, len(missing), size):
                    chunk = tuple(missing[i : i + size])
                    tasks.append(Task(c, mode, backend, chunk, grid.name, engine))
    return tasks


def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)  # the sweep is gone: stop computing at once
        time.sleep(0.2)


def _worker_init(parent: int, found: Registrations) -> None:
    """Workers ignore Ctrl-C and SIGTERM sent to the whole process group (the sweep handles
    them and stops its workers), exit when the sweep dies, and know every backend and metric
    the sweep knows (`found`: `museum_mj.lab.tasks.registrations()`, a user's included)."""
    adopt(found)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _stop(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel what is queued and kill the workers."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.kill()


def execute(
    tasks: list[Task], on_rows: Callable[[list[dict[str, Any]]], None], workers: int
) -> None:
    """Run tasks: batches of thread-pool backends here, one at a time (their threads use
    every core), the rest in `workers` processes; `on_rows` receives each batch's rows as it
    ends."""
    pooled = [t for t in tasks if backend_table.capabilities(t.backend).threads == "pool"]
    single = [t for t in tasks if backend_table.capabilities(t.backend).threads != "pool"]
    for task in pooled:
        on_rows(run_task(task))
    if not single:
        return
    if workers == 1:
        for task in single:
            on_rows(run_task(task))
        return
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        workers,
        mp_context=context,
        initializer=_worker_init,
        initargs=(os.getpid(), registrations()),
    )
    try:
        # a process per core, so one thread each (`run_task`'s nthread)
        pending: set[Future[list[dict[str, Any]]]] = {pool.submit(run_task, t, 1) for t in single}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                try:
                    rows = future.result()
                except BrokenProcessPool:
                    raise executors.ExecutorFailed(
                        "a worker process died (killed, or out of memory?); finished episodes "
                        "are kept, rerun to resume"
                    ) from None
                on_rows(rows)
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown(wait=True)


def check_batch_memory(configs: list[Any], modes: tuple[str, ...], n_episodes: int) -> None:
    """ConfigError, before anything runs, if a batch of any configuration and mode would
    exceed the memory limit (`museum_mj.sim.limits`)."""
    from museum_mj.control.weighting import policy_memory
    from museum_mj.sim.limits import check_memory

    for c in configs:
        for mode in modes:
            check_memory(c.scenario, n_episodes, policy_memory(mode, c.scenario, n_episodes))


def run_sweep(
    grid: Grid,
    out: Path,
    *,
    modes: tuple[str, ...] | None = None,
    backends: tuple[str, ...] | None = None,
    config: dict[str, Any] | None = None,
    workers: int | None = None,
    say: Callable[[str], None] = print,
    executor: Callable[..., None] | None = None,
) -> int:
    """Run every missing episode of `grid` into OUT/results.jsonl; returns the number run.

    executor: runs the batches, called as executor(tasks, on_rows, workers), e.g. a
    `museum_mj.lab.executors.RayExecutor`; default `execute` with `workers` processes.
    Raises ConfigError (before anything runs) for a folder of another grid or configuration,
    a folder in use by another sweep, or unreadable results; such a refusal removes the lock
    file, manifest and folder this call created. OutputError when a file cannot be written
    or `out` is deleted or replaced while the sweep runs (it is not recreated).
    """
    from museum_mj.control.weighting import policy_class
    from museum_mj.lab.progress import progress_bar

    modes = modes or grid.modes
    backends = backends or grid.backends
    for mode in modes:
        policy_class(mode)
        resolve_engine(mode, grid.engine)  # "compiled" for a plug-in policy: refused here
    configs = grids.configurations(grid, grid.steps, config)
    check_batch_memory(configs, modes, min(grid.episodes, grids.BATCH_EPISODES))
    store = inside(out, out / "results.jsonl")
    before = {p for p in (out, out / ".lock", out / MANIFEST) if os.path.lexists(p)}
    with folder_lock(out):
        folder = SweepFolder(out)
        try:
            rows, _ = read_rows(store)
            manifest = _read_manifest(out)
            check_folder(rows, manifest, grid, configs)
            cut = repair_torn_tail(store)  # only once the folder is accepted
            if cut:
                say(f"museum_mj.sweep: cut a torn last line ({cut} bytes) into {store}.torn")
            for c in configs:
                manifest[c.fingerprint] = {
                    "variant": c.variant,
                    "scenario": c.scenario.name,
                    "group": c.scenario.group,
                    "steps": c.scenario.steps,
                    "overrides": c.overrides,
                    "resolved": grids.resolved(c.scenario),
                }
            with writing(out / MANIFEST):
                text = json.dumps(manifest, indent=1, sort_keys=True)
                write_atomic(inside(out, out / MANIFEST), text)
            tasks = plan(grid, configs, modes, backends, {row_key(r) for r in rows})
            total = sum(len(t.seeds) for t in tasks)
            with progress_bar(total, f"{grid.name} episodes") as bar:

                def write(batch: list[dict[str, Any]]) -> None:
                    folder.append(batch)
                    bar.update(len(batch))

                if executor is None:
                    execute(tasks, write, workers or min(2, os.cpu_count() or 1))
                else:
                    executor(tasks, write, workers)
            folder.check()
        except (ConfigError, UsageError):
            if not folder.appended:  # a refusal leaves the folder as it found it
                forget_created(out, before)
            raise
        finally:
            folder.close()
    return total


def _read_manifest(out: Path) -> dict[str, Any]:
    return read_manifest(out / MANIFEST)  # checked as the report checks it


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m museum_mj.sweep",
        description=__doc__.split("\n")[0],
        epilog=f"Bounds: --episodes <= {grids.MAX_EPISODES}, --steps <= {grids.MAX_STEPS}; "
        f"memory is bounded by batches of {grids.BATCH_EPISODES} episodes. {EXIT_STATUS}",
    )
    p.add_argument("grid", type=Path, help="grid file, e.g. experiments/paper.toml")
    p.add_argument(
        "--backend",
        choices=[*sorted(backend_table.names()), "both"],
        default=None,
        help="backends to run (default: the grid's); both: the twin and every physical "
        "backend but the opt-in ones (mjwarp: name it)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default=None,
        help="what runs the controllers: compiled or reference (the NumPy controllers, the "
        "only engine of plug-in policies); default: the grid's engine, else compiled for the "
        "paper's modes and reference for a plug-in policy",
    )
    p.add_argument(
        "--modes",
        nargs="+",
        default=None,
        help="weight policies (default: the grid's): apf, all-adjust, learning or "
        "package.module:ClassName",
    )
    p.add_argument("--episodes", type=int, default=None, help="episodes per configuration")
    p.add_argument("--steps", type=int, default=None, help="control steps per episode")
    p.add_argument("--seeds", default=None, metavar="A:B", help="seeds A .. B-1")
    p.add_argument("--config", type=Path, default=None, help="TOML overrides for every variant")
    p.add_argument(
        "--out", type=Path, default=None, help="output folder (default experiments/results/<grid>)"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes for the batches of one-thread backends (the kinematic twin); with "
        "--executor ray, batches at once "
        "(default: as many as the cluster's CPUs take)",
    )
    p.add_argument(
        "--executor",
        choices=["local", "ray"],
        default="local",
        help="local: this machine's cores; ray: Ray tasks (pip install '.[ray]')",
    )
    p.add_argument(
        "--address",
        default=None,
        help="with --executor ray: the Ray cluster to use, e.g. auto or ray://HEAD:10001 "
        "(default: RAY_ADDRESS, as in a Ray job, else a local Ray instance for this sweep)",
    )
    p.add_argument("--no-report", action="store_true", help="skip REPORT.md and figures")
    return p


def resolve_grid(args: argparse.Namespace) -> tuple[Grid, dict[str, Any] | None]:
    """The grid with the command line's overrides, and the --config table."""
    grid = grids.load_grid(args.grid)
    changes: dict[str, Any] = {}
    if args.episodes is not None:
        changes["episodes"] = grids.positive_count("--episodes", args.episodes, grids.MAX_EPISODES)
    if args.steps is not None:
        changes["steps"] = grids.positive_count("--steps", args.steps, grids.MAX_STEPS)
    if args.seeds is not None:
        changes["first_seed"], changes["episodes"] = grids.parse_seeds(args.seeds)
    if args.backend is not None:
        both = args.backend == "both"
        changes["backends"] = backend_table.paired() if both else (args.backend,)
    if args.modes is not None:
        changes["modes"] = tuple(dict.fromkeys(args.modes))
    if args.engine is not None:
        changes["engine"] = args.engine
    if args.workers is not None:
        grids.positive_count("--workers", args.workers, 64)
    if args.address is not None and args.executor != "ray":
        raise UsageError("--address: needs --executor ray")
    config = None
    if args.config is not None:
        config = grids.read_toml(args.config, "--config")
        grids.check_overrides(config, "--config")
    return replace(grid, **changes), config


def main(argv: list[str] | None = None) -> int:
    """The command line; exit codes as `museum_mj.lab.cli` (143 on SIGTERM as well)."""
    where: list[Path] = []  # the output folder, once known

    def body() -> int:
        args = build_parser().parse_args(argv)
        grid, config = resolve_grid(args)
        out = args.out or Path("experiments") / "results" / grid.name
        where.append(out)
        Scenario.preset(grid.scenarios[0])  # the package imports before anything runs
        executor = executors.RayExecutor(args.address) if args.executor == "ray" else None
        try:
            with writing(out):  # what names no file of its own (the lock) names the folder
                n = run_sweep(grid, out, config=config, workers=args.workers, executor=executor)
        finally:
            if executor is not None:
                executor.close()
        print(f"museum_mj.sweep: {n} episodes run; results in {out / 'results.jsonl'}")
        if not args.no_report:
            from museum_mj.lab.report import write_report

            with writing(out):
                print(f"museum_mj.sweep: report {write_report(out)}")
        return 0

    def stopped() -> str:
        kept = f" in {where[0] / 'results.jsonl'}" if where else ""
        return f"; finished episodes are kept{kept}, rerun to resume"

    return cli_main("museum_mj.sweep", body, stopped)


if __name__ == "__main__":
    sys.exit(main())
