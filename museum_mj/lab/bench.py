"""python -m museum_mj.bench [--json] [--quick] [--out FILE]: this machine's throughput, in one run.

Measures, for the 3 targets + 3 robots model with the scenario's substeps:
- raw batched physics (mujoco.batch.Batch, constant controls, no controller) on 1 and 2 threads;
- the full pipeline (sensing, learner, APF, drive law, metrics) in learning mode on mujoco,
  in control steps/s, and its ratio to raw physics on the same batch and threads;
- the kinematic backend's full pipeline in episode-steps/s;
- step + render + encode frames/s at 640x480 (`measure_fps`);
- the estimated wall time of the paper's grid (12 configurations x 100 episodes x 20000 steps)
  on each backend, from the measured rates of both scenarios;
- the compiled twin (issue 14, `museum_mj.lab.bench_twin`) beside `run_episodes` kinematic,
  its results checked equal first, and its step kernel's first-call time (--cold-compile:
  also with an empty kernel cache, in a subprocess).
--engine compiled|reference: the engine of the pipelines' `run_episodes` (default: each mode's
own, `museum_mj.episode.resolve_engine`); the compiled-twin section runs both.
Timings on a shared machine are noisy: compare the ratios of one run. With --out FILE the
report is also written, as JSON, to FILE (a temporary file, then a rename).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.episode import ENGINES, resolve_engine
from museum_mj.lab.bench_twin import compiled_twin, format_section
from museum_mj.lab.cli import EXIT_STATUS, Parser, check_output_file, cli_main, writing
from museum_mj.sim.scenario import Scenario

PAPER_EPISODES = 100
PAPER_STEPS = 20000
PAPER_CONFIGS_PER_SCENARIO = 6  # 3 modes x 2 groups


def machine() -> dict[str, Any]:
    import mujoco

    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "gl": os.environ.get("MUJOCO_GL"),
    }


def raw_physics(sc: Scenario, nsim: int, nthread: int, control_steps: int) -> float:
    """Physics steps/s of a batch under constant controls, no Python in the loop."""
    import mujoco.batch

    from museum_mj.sim.world import compile_world

    model, _ = compile_world(sc)
    batch = mujoco.batch.Batch(model, nsim, nthread)
    batch.bind("ctrl")[:] = 0.5 * sc.robots[0].max_wheel_speed
    batch.step(nstep=sc.substeps)
    start = time.perf_counter()
    for _ in range(control_steps):
        batch.step(nstep=sc.substeps)
    return nsim * control_steps * sc.substeps / (time.perf_counter() - start)


def pipeline(
    sc: Scenario, backend: str, nsim: int, control_steps: int, engine: str | None = None
) -> float:
    """Episode control steps/s of the full learning pipeline on a batch of nsim episodes, on
    `engine` (None: the default, `museum_mj.episode.resolve_engine`)."""
    from museum_mj.episode import run_episodes
    from museum_mj.sim.backends import make_batch

    seeds = list(range(nsim))
    sim = make_batch(sc, backend, seeds)
    warm_up = min(50, control_steps)
    run_episodes(sc, "learning", sim, seeds, steps=warm_up, engine=engine)
    start = time.perf_counter()
    run_episodes(sc, "learning", sim, seeds, steps=control_steps, engine=engine)
    return nsim * control_steps / (time.perf_counter() - start)


def parallel_pipeline(
    sc: Scenario,
    backend: str,
    nsim: int,
    control_steps: int,
    workers: int,
    engine: str | None = None,
) -> float:
    """Summed episode-steps/s of `workers` processes each running `pipeline` at once, as the
    kinematic sweep does (numpy in one process uses one core)."""
    if workers == 1:
        return pipeline(sc, backend, nsim, control_steps, engine)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        rates = pool.map(
            pipeline,
            [sc] * workers,
            [backend] * workers,
            [nsim] * workers,
            [control_steps] * workers,
            [engine] * workers,
        )
        return float(sum(rates))


def measure_fps(
    scenario: Scenario,
    n_frames: int = 300,
    width: int = 640,
    height: int = 480,
    quality: str = "fast",
) -> dict[str, float | int | str]:
    """Frames per second of step + render + encode on the mujoco backend.

    Each frame: one control step of the mujoco backend (all wheels at 5 rad/s), a frame of
    the overview camera with a 3-line overlay, and an H.264 encode into a temporary MP4. The
    renderer's set-up is not timed; closing the video (ffmpeg finishing) is.

    Args:
        n_frames: frames to time; width, height: frame size, pixels; quality: "fast" or "high".
    Returns:
        {"fps": frames per second of the whole loop, "step_fps", "render_fps", "encode_fps"
        (each stage alone, frames/s; the encoder runs in a separate ffmpeg process, so its
        figure is the time spent handing it frames), "frames", "seconds" (wall time, s),
        "width", "height", "quality", "gl" (the GL backend)}.
    """
    from museum_mj import gl, make_backend
    from museum_mj.sim.world import compile_world
    from museum_mj.viz.render import MuseumRenderer
    from museum_mj.viz.video import VideoWriter

    sim = make_backend(scenario, "mujoco", seed=0)
    model, index = compile_world(scenario)
    speeds = np.full((scenario.n_robots, 2), 5.0)
    weights = np.ones(scenario.n_robots)
    observers = np.zeros(scenario.n_targets, dtype=int)
    spent = {"step": 0.0, "render": 0.0, "encode": 0.0}
    with (
        MuseumRenderer(model, index, scenario, width, height, quality=quality) as renderer,
        tempfile.TemporaryDirectory() as tmp,
    ):
        start = time.perf_counter()
        with VideoWriter(Path(tmp) / "fps.mp4") as video:
            for k in range(n_frames):
                t0 = time.perf_counter()
                sim.set_wheel_speeds(speeds)
                sim.step()
                poses, targets = sim.robot_poses(), sim.target_positions()
                t1 = time.perf_counter()
                image = renderer.frame(
                    poses,
                    targets,
                    weights,
                    observers,
                    [f"t = {sim.time:6.2f} s", "mode fps", f"frame {k}"],
                )
                t2 = time.perf_counter()
                video.append(image)
                spent["step"] += t1 - t0
                spent["render"] += t2 - t1
                spent["encode"] += time.perf_counter() - t2
            t3 = time.perf_counter()
        spent["encode"] += time.perf_counter() - t3
        seconds = time.perf_counter() - start
    return {
        "fps": n_frames / seconds,
        **{f"{k}_fps": n_frames / max(v, 1e-12) for k, v in spent.items()},
        "frames": n_frames,
        "seconds": seconds,
        "width": width,
        "height": height,
        "quality": quality,
        "gl": gl.select_backend(),
    }


def render_fps(sc: Scenario, frames: int) -> float | None:
    """`measure_fps` at 640x480, frames/s; None (and a line on stderr) without GL."""
    from museum_mj import gl

    try:
        gl.select_backend()
    except gl.RenderUnavailable as err:
        print(f"museum_mj.bench: rendering skipped: {err}", file=sys.stderr)
        return None
    return float(measure_fps(sc, n_frames=frames, width=640, height=480)["fps"])


def paper_grid_minutes(rate_3t3r: float, rate_1t2r: float) -> float:
    """Estimated minutes of the paper's grid from the episode-steps/s of both scenarios."""
    per_scenario = PAPER_CONFIGS_PER_SCENARIO * PAPER_EPISODES * PAPER_STEPS
    return per_scenario * (1 / rate_3t3r + 1 / rate_1t2r) / 60


def _median_of(repeats: int, measure: Any) -> float:
    return float(np.median([measure() for _ in range(repeats)]))


def run_bench(quick: bool, cold_compile: bool = False, engine: str | None = None) -> dict[str, Any]:
    """Every figure of the module docstring; `engine` runs the pipelines (None: the default)."""
    sc = Scenario.preset("3t3r")
    small = Scenario.preset("1t2r")
    nsim = 16 if quick else PAPER_EPISODES
    steps = 20 if quick else 1000
    repeats = 1 if quick else 3
    twin = compiled_twin(nsim, steps * 2, repeats, paper_grid_minutes, cold=cold_compile)
    # interleaved repeats, medians: the machine is shared and its load drifts
    one, two, ratio, mj = [], [], [], []
    for _ in range(repeats):
        one.append(raw_physics(sc, nsim, 1, steps // 2))
        two.append(raw_physics(sc, nsim, 2, steps))
        mj.append(pipeline(sc, "mujoco", nsim, steps, engine))
        ratio.append(mj[-1] / (two[-1] / sc.substeps))
    one, two, mj_rate = float(np.median(one)), float(np.median(two)), float(np.median(mj))
    mj_rate_small = _median_of(repeats, lambda: pipeline(small, "mujoco", nsim, steps, engine))
    kin_rate = _median_of(repeats, lambda: pipeline(sc, "kinematic", nsim, steps * 2, engine))
    workers = min(2, os.cpu_count() or 1)  # the kinematic sweep runs a process per core
    kin_sweep = parallel_pipeline(sc, "kinematic", nsim, steps * 2, workers, engine)
    kin_sweep_small = parallel_pipeline(small, "kinematic", nsim, steps * 2, workers, engine)
    raw_control = two / sc.substeps
    return {
        "quick": quick,
        "repeats": repeats,
        "machine": machine(),
        "model": "3t3r",
        "batch_episodes": nsim,
        "substeps": sc.substeps,
        "physics_dt_s": sc.physics_dt,
        "control_dt_s": sc.control_dt,
        "raw_physics_steps_per_s": {"1_thread": one, "2_threads": two},
        "thread_scaling": two / one,
        "pipeline_engine": resolve_engine("learning", engine),
        "pipeline_control_steps_per_s": mj_rate,
        "raw_physics_control_steps_per_s": raw_control,
        "pipeline_to_raw_physics_ratio": float(np.median(ratio)),
        "kinematic_episode_steps_per_s": kin_rate,
        "kinematic_sweep_episode_steps_per_s": kin_sweep,
        "kinematic_sweep_workers": workers,
        "render_fps": render_fps(sc, 30 if quick else 300),
        "paper_grid_minutes_mujoco": paper_grid_minutes(mj_rate, mj_rate_small),
        "paper_grid_minutes_kinematic": paper_grid_minutes(kin_sweep, kin_sweep_small),
        "compiled_twin": twin,
    }


def format_report(r: dict[str, Any]) -> str:
    raw = r["raw_physics_steps_per_s"]
    fps = "unavailable" if r["render_fps"] is None else f"{r['render_fps']:.0f} frames/s"
    return "\n".join(
        [
            f"machine: {r['machine']['cpu']}, {r['machine']['cores']} cores, "
            f"mujoco {r['machine']['mujoco']}",
            f"3t3r, batch of {r['batch_episodes']}, {r['substeps']} substeps of "
            f"{r['physics_dt_s'] * 1000:.0f} ms",
            f"raw physics      {raw['1_thread']:9.0f} steps/s on 1 thread, "
            f"{raw['2_threads']:9.0f} on 2 ({r['thread_scaling']:.2f}x)",
            f"full pipeline    {r['pipeline_control_steps_per_s']:9.0f} control steps/s "
            f"= {r['pipeline_to_raw_physics_ratio']:.2f} x raw physics (median of paired runs)",
            f"kinematic        {r['kinematic_episode_steps_per_s']:9.0f} episode-steps/s "
            "in one process, "
            f"{r['kinematic_sweep_episode_steps_per_s']:.0f} in {r['kinematic_sweep_workers']}",
            f"render + encode  {fps} at 640x480",
            f"paper grid       {r['paper_grid_minutes_mujoco']:.1f} min on mujoco, "
            f"{r['paper_grid_minutes_kinematic']:.1f} min on kinematic",
            *format_section(r["compiled_twin"]),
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
        help="also time the step kernel's first call with an empty Warp kernel cache (~10 s)",
    )
    p.add_argument(
        "--out", type=Path, default=None, metavar="FILE", help="also write the report as JSON"
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default=None,
        help="engine of the pipelines (default: compiled for the paper's modes)",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    return cli_main("museum_mj.bench", lambda: _main(build_parser().parse_args(argv)))


def _main(args: argparse.Namespace) -> int:
    if args.out is not None:
        check_output_file(args.out, "--out")
    # no --engine: run_bench's own default, so a stand-in without the argument still works
    engine = {} if args.engine is None else {"engine": args.engine}
    report = run_bench(args.quick, args.cold_compile, **engine)
    if args.out is not None:
        with writing(args.out):
            write_atomic(args.out, json.dumps(report, indent=2) + "\n")
    print(json.dumps(report) if args.json else format_report(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
