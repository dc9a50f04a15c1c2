"""python -m museum_mj.bench [--json] [--quick] [--cold-compile] [--engine E] [--out FILE]:
this machine's throughput, in one run, on both engines (`museum_mj.episode.ENGINES`).

Every figure is for learning mode (the paper's costliest), in episode-steps/s (one control
step of one episode); each configuration's engines are first checked to give equal results
on the very episodes then timed (a difference: one line, exit 1), then timed alternately.
- twin: 1t2r and 3t3r on the kinematic twin, one process, at batch 100 and at the sweep's
  batch (`museum_mj.lab.grid.BATCH_EPISODES`), compiled (on a host thread per core, and on
  one; its timed runs `LONG_RUN` times longer) beside reference (`museum_mj.lab.bench_twin`);
- mujoco: both scenarios at batch 100 on 2 threads, and the 3t3r pipeline against a replay of
  its own recorded commands with no controller, physics only, on one batch, in lanes stepped
  from the host and in lanes of blocks as the compiled pipeline runs (pipeline / the fastest
  replay way; the one-batch replay's and the compiled pipeline's thread scaling from 1 to 2
  threads; `museum_mj.lab.bench_mujoco`);
- paper grid: the estimated wall time of the paper's grid (12 configurations x 100 episodes x
  20000 steps) per backend and engine, from the rates of both scenarios: on the twin with
  the sweep's worker processes at its batch, on mujoco from one process's rates;
- compile: the engine kernels' first call in this process, cached or compiled now
  (--cold-compile: also with an empty kernel cache, in a subprocess, ~10 s);
- team size: the compiled twin with R robots and R targets, R = 2, 4, .. 32, on one thread,
  and the log-log slope of the cost against R;
- step + render + encode frames/s at 640x480 (`measure_fps`).
--backend B measures the physical backend B alone, its batch scaling on `--device`
(`museum_mj.lab.bench_mjwarp`, made for MuJoCo Warp: `--backend mjwarp`, on a GPU when
present; without one it reports the CPU's figures and says the GPU was absent).
--engine E measures E alone (no equality check, no ratios; the team-size section needs the
compiled engine). Timings on a shared machine are noisy: compare the ratios of one run. With
--out FILE the report is also written, as JSON, to FILE (a temporary file, then a rename).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from museum_mj.atomic import write_atomic
from museum_mj.episode import ENGINES
from museum_mj.lab import grid as grids
from museum_mj.lab.bench_machine import PAPER_EPISODES, machine, paper_grid_minutes
from museum_mj.lab.bench_mujoco import format_mujoco, mujoco_engines
from museum_mj.lab.bench_render import measure_fps as measure_fps  # re-exported, as before
from museum_mj.lab.bench_render import render_fps
from museum_mj.lab.bench_twin import (
    LONG_RUN,
    SCENARIOS,
    compile_times,
    format_compile,
    format_scaling,
    format_twin,
    run_steps,
    team_scaling,
    twin_engines,
)
from museum_mj.lab.cli import (
    EXIT_STATUS,
    Parser,
    UsageError,
    check_output_file,
    cli_main,
    writing,
)
from museum_mj.sim import backend_table
from museum_mj.sim.scenario import MAX_ROBOTS, Scenario


def pipeline(
    sc: Scenario, backend: str, nsim: int, control_steps: int, engine: str | None = None,
    threads: int | None = None,
) -> float:  # fmt: skip
    """Episode control steps/s of the full learning pipeline on a batch of nsim episodes, on
    `engine` (None: the default, `museum_mj.episode.resolve_engine`), run as the sweep runs
    it (`museum_mj.lab.tasks.run_task`): the twin (`Capabilities.twin`) by name, so that the
    compiled engine steps it in its kernel (a batch object would be stepped on the host), any
    other backend (mujoco) as a batch built before the timing; `threads` the compiled twin's
    host threads (`museum_mj.episode.run_episodes`; the sweep's workers run one each)."""
    from museum_mj.episode import run_episodes
    from museum_mj.sim.backends import make_batch

    seeds = list(range(nsim))
    sim = backend if backend_table.capabilities(backend).twin else make_batch(sc, backend, seeds)
    warm_up = min(50, control_steps)
    run_episodes(sc, "learning", sim, seeds, steps=warm_up, engine=engine, threads=threads)
    start = time.perf_counter()
    run_episodes(sc, "learning", sim, seeds, steps=control_steps, engine=engine, threads=threads)
    return nsim * control_steps / (time.perf_counter() - start)


def sweep_rates(jobs: list[tuple[Scenario, str]], batch: int, steps: int | dict[str, int],
                workers: int) -> list[float]:  # fmt: skip
    """For each (scenario, engine) of `jobs`, the summed episode-steps/s of `workers`
    processes each running `pipeline` on the kinematic twin at once, as the sweep does (one
    process per core, one thread each), for `steps` control steps (or per engine); one pool
    of spawned processes serves every job."""
    twin = backend_table.twin()
    per = steps if isinstance(steps, dict) else {e: steps for _, e in jobs}
    if workers == 1:
        return [pipeline(sc, twin, batch, per[e], e) for sc, e in jobs]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        return [
            float(sum(pool.map(pipeline, [sc] * workers, [twin] * workers, [batch] * workers,
                               [per[e]] * workers, [e] * workers, [1] * workers)))
            for sc, e in jobs
        ]  # fmt: skip


@dataclass(frozen=True)
class Sizes:
    """How much the bench runs: episodes per batch (besides the sweep's `BATCH_EPISODES`),
    timed rounds, about the episode-steps per timed twin run (`bench_twin.run_steps`),
    control steps per mujoco run, the team sizes, about the episode-steps per team-size run,
    frames, and the twin sweep's worker processes."""

    batch: int
    repeats: int
    twin_work: int
    mujoco_steps: int
    team_robots: tuple[int, ...]
    team_work: int
    render_frames: int
    workers: int


WORKERS = min(2, os.cpu_count() or 1)  # the kinematic sweep runs a process per core
TEAMS = tuple(2**k for k in range(1, MAX_ROBOTS.bit_length()))  # 2, 4, ... 32 robots
# mujoco runs of 8 draw blocks: a run's fixed costs (streams, start, the learner's report,
# ~50 ms for 100 episodes) are ~10 % of a 500-step run's time, ~1 % of these, ~0.2 % of a
# sweep's 20000-step episodes (at 1536 steps they were 1.5-2 %, a third of what the compiled
# pipeline costs on top of MuJoCo)
FULL = Sizes(PAPER_EPISODES, 3, 200_000, 4096, TEAMS, 100_000, 300, WORKERS)
QUICK = Sizes(PAPER_EPISODES, 1, 2_000, 20, TEAMS, 2_000, 30, WORKERS)  # runs, not speed


def run_bench(quick: bool, cold_compile: bool = False, engine: str | None = None) -> dict[str, Any]:
    """Every figure of the module docstring, on both engines or on `engine` alone.

    Raises:
        EngineMismatch: the engines' results differ on a configuration (nothing is timed).
    """
    size = QUICK if quick else FULL
    engines = ENGINES if engine is None else (engine,)
    compiled = compile_times(cold_compile)  # first: nothing else has loaded the kernels yet
    sweep_batch = grids.BATCH_EPISODES  # read now: the sweep's batch may change
    batches = sorted({size.batch, sweep_batch})
    twin = twin_engines(engines, batches, size.twin_work, size.repeats)
    mj = mujoco_engines(engines, size.batch, size.mujoco_steps, size.repeats)
    steps = {e: run_steps(size.twin_work * (LONG_RUN if e == "compiled" else 1), sweep_batch)
             for e in engines}  # fmt: skip
    jobs = [(Scenario.preset(n), e) for n in SCENARIOS for e in engines]
    swept = iter(sweep_rates(jobs, sweep_batch, steps, size.workers))
    sweep = {n: {e: next(swept) for e in engines} for n in SCENARIOS}
    mj_rates = mj["episode_steps_per_s"]
    team = None
    if "compiled" in engines:
        team = team_scaling(size.team_robots, size.batch, size.team_work, size.repeats)
    return {
        "quick": quick,
        "repeats": size.repeats,
        "machine": machine(),
        "engines": list(engines),
        "results_equal": True if len(engines) == 2 else None,
        "twin": twin,
        "mujoco": mj,
        "paper_grid": {
            "kinematic_minutes": {
                e: paper_grid_minutes(sweep["3t3r"][e], sweep["1t2r"][e]) for e in engines
            },  # fmt: skip
            "mujoco_minutes": {
                e: paper_grid_minutes(mj_rates["3t3r"][e], mj_rates["1t2r"][e]) for e in engines
            },  # fmt: skip
            "kinematic_workers": size.workers,
            "kinematic_batch_episodes": sweep_batch,
            "kinematic_sweep_episode_steps_per_s": sweep,
            "mujoco_batch_episodes": size.batch,
        },
        "compile": compiled,
        "team_scaling": team,
        "render_fps": render_fps(Scenario.preset("3t3r"), size.render_frames),
    }


def format_report(r: dict[str, Any]) -> str:
    fps = "unavailable" if r["render_fps"] is None else f"{r['render_fps']:.0f} frames/s"
    g = r["paper_grid"]
    equal = ("results equal on every configuration timed" if r["results_equal"]
             else "one engine, nothing compared")  # fmt: skip
    where = {"kinematic": f"{g['kinematic_workers']} sweep workers, batch of "
                          f"{g['kinematic_batch_episodes']}",
             "mujoco": f"one process, batch of {g['mujoco_batch_episodes']}"}  # fmt: skip
    grid = [f"  {backend} ({where[backend]}): "
            + ", ".join(f"{e} {m:.2f} min" for e, m in g[f"{backend}_minutes"].items())
            for backend in where]  # fmt: skip
    m = r["machine"]
    return "\n".join(
        [
            f"machine: {m['cpu']}, {m['cores']} cores, mujoco {m['mujoco']}",
            f"engines: {', '.join(r['engines'])}: {equal}",
            *format_twin(r["twin"]),
            *format_mujoco(r["mujoco"]),
            "paper grid (2400 episodes x 20000 steps), estimated:",
            *grid,
            format_compile(r["compile"]),
            *([] if r["team_scaling"] is None else format_scaling(r["team_scaling"])),
            f"render + encode  {fps} at 640x480",
        ]
    )


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m museum_mj.bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=EXIT_STATUS,
    )
    p.add_argument("--json", action="store_true", help="print the results as one JSON line")
    p.add_argument("--quick", action="store_true", help="tiny sizes (for CI: runs, not speed)")
    p.add_argument(
        "--cold-compile",
        action="store_true",
        help="also time the engine's first call with an empty Warp kernel cache (~10 s)",
    )
    p.add_argument(
        "--out", type=Path, default=None, metavar="FILE", help="also write the report as JSON"
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default=None,
        help="measure this engine alone (default: both, side by side, checked equal)",
    )
    p.add_argument(
        "--backend",
        choices=sorted(backend_table.BACKENDS),
        default=None,
        help="measure this physical backend's batch scaling alone (museum_mj.lab.bench_mjwarp)",
    )
    p.add_argument(
        "--device",
        choices=backend_table.WARP_DEVICES,
        default=None,
        help="with --backend: where a backend that can use a GPU computes (default: cuda "
        "when Warp finds one, else cpu)",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    return cli_main("museum_mj.bench", lambda: _main(build_parser().parse_args(argv)))


def _main(args: argparse.Namespace) -> int:
    if args.out is not None:
        check_output_file(args.out, "--out")
    if args.backend is not None:
        return _backend_bench(args)
    # no --engine: run_bench's own default, so a stand-in without the argument still works
    engine = {} if args.engine is None else {"engine": args.engine}
    report = run_bench(args.quick, args.cold_compile, **engine)
    if args.out is not None:
        with writing(args.out):
            write_atomic(args.out, json.dumps(report, indent=2) + "\n")
    print(json.dumps(report) if args.json else format_report(report))
    return 0


def _backend_bench(args: argparse.Namespace) -> int:
    """`--backend B`: B's batch scaling (`museum_mj.lab.bench_mjwarp`) on `--device`."""
    from museum_mj.lab import bench_mjwarp

    if not backend_table.is_physical(args.backend):
        raise UsageError(f"--backend: {args.backend!r} is not a physical backend")
    with backend_table.device(args.device):
        report = bench_mjwarp.run(args.backend, args.quick)
    if args.out is not None:
        with writing(args.out):
            write_atomic(args.out, json.dumps(report, indent=2) + "\n")
    print(json.dumps(report) if args.json else bench_mjwarp.format_report(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
