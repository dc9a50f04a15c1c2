"""python -m museum_mj.run: one episode of the museum, its metrics, optionally its video.

    python -m museum_mj.run --mode learning --video
    python -m museum_mj.run --mode apf --scenario 3t3r --group heterogeneous --backend kinematic \
        --steps 5000 --seed 3 --json
    python -m museum_mj.run --backend kinematic --viewer --viewer-speed 4   # live, 4x real time
    python -m museum_mj.run --mode learning --backend kinematic --engine reference  # NumPy path

Results are appended to OUT/results.jsonl (one JSON line per run, flushed, once the run's other
files are written); the run's full summary goes to OUT/<run name>.json, its learning trace
(weights over time, final state-action values) to OUT/<run name>.npz, a plot of the weights
over time to OUT/<run name>_weights.png and, with --video, the video to OUT/<run name>.mp4;
each file is written under a temporary name and renamed (`museum_mj.atomic`), so a file
under its final name is always whole. --viewer shows the episode live in MuJoCo's viewer
(`museum_mj.viz.live`); closing its window stops the run as Ctrl-C does. --engine picks what
runs the controllers (`museum_mj.episode.resolve_engine`; the row records it): compiled (the
default for the paper's modes) or reference (the NumPy controllers, the only engine of a
plug-in policy).

Exit status (`museum_mj.lab.cli`), with one line on standard error for every failure:
  0  done;
  1  the simulation diverged, the policy failed, or an output could not be written (disk
     full, I/O error; the line names the file): the command line was right but the run failed;
  2  bad arguments, configuration, video options or output paths, all detected before
     anything is simulated;
  130  interrupted (Ctrl-C); 143  terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from museum_mj import metric_table
from museum_mj.atomic import atomic_path, write_atomic
from museum_mj.control.weighting import MODES
from museum_mj.episode import ENGINES, resolve_engine
from museum_mj.lab.cli import (
    EXIT_STATUS,
    Parser,
    UsageError,
    check_mode,
    check_output_dir,
    check_output_file,
    cli_main,
    writing,
)
from museum_mj.lab.store import append_jsonl
from museum_mj.sim import backend_table
from museum_mj.sim.backend_table import BACKENDS
from museum_mj.sim.limits import MAX_STEPS, check_steps
from museum_mj.sim.scenario import GROUPS, PRESETS, ConfigError, Scenario

DEFAULT_VIDEO_EVERY = 10  # 20000 steps -> 2000 frames -> 67 s at 30 frames/s (9.6x real time)
# The weight trace is kept in memory as steps x robots float32: MAX_STEPS = 10^7 steps of 3
# robots are 120 MB (twice that side by side), 3.7 days of museum time.
# The recorded states wait in memory (about 1 kB each) until the episode ends and they are
# rendered (about 100 frames/s): 10^5 frames are 100 MB, 17 min of rendering, 56 min of video.
MAX_VIDEO_FRAMES = 100_000
MAX_VIDEO_FPS = 1000  # frames/s; libx264 takes it (checked), far beyond what players show


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m museum_mj.run",
        description=__doc__.split("\n")[0],
        epilog=EXIT_STATUS,
    )
    p.add_argument(
        "--mode",
        default="learning",
        help=f"weight policy: one of {', '.join(MODES)}, or package.module:ClassName",
    )
    p.add_argument(
        "--scenario",
        choices=sorted(PRESETS),
        default="1t2r",
        help="1t2r: 1 target + 2 robots; 3t3r: 3 targets + 3 robots",
    )
    p.add_argument(
        "--group",
        choices=GROUPS,
        default="homogeneous",
        help="heterogeneous: robot 0 is 30%% faster",
    )
    p.add_argument("--backend", choices=sorted(BACKENDS), default="mujoco")
    p.add_argument(
        "--device",
        choices=backend_table.WARP_DEVICES,
        default=None,
        help="where a backend that can use a GPU computes (mjwarp): cuda or cpu (default: "
        "cuda when Warp finds one, else cpu)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default=None,
        help="what runs the controllers: compiled or reference (the NumPy controllers, the "
        "only engine of plug-in policies); default: compiled for the paper's modes, "
        "reference for a plug-in policy",
    )
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        help=f"control steps (default: the scenario's, the paper's 20000); at most {MAX_STEPS}, "
        "since the weight trace is kept in memory as steps x robots float32",
    )
    p.add_argument("--seed", type=int, default=0, help="episode seed (start poses, targets, noise)")
    p.add_argument("--config", type=Path, default=None, help="TOML file of scenario overrides")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    p.add_argument(
        "--video",
        nargs="?",
        const="",
        default=None,
        metavar="PATH",
        help="write an MP4 (default path: OUT/<run name>.mp4)",
    )
    p.add_argument(
        "--video-fps",
        type=int,
        default=30,
        help=f"frames per second of the video, at most {MAX_VIDEO_FPS}",
    )
    p.add_argument(
        "--video-every",
        type=int,
        default=DEFAULT_VIDEO_EVERY,
        metavar="K",
        help=f"one frame every K control steps; at most {MAX_VIDEO_FRAMES} frames "
        "(they are kept in memory until the episode ends)",
    )
    p.add_argument(
        "--width",
        type=int,
        default=640,
        help="frame width, pixels: even (H.264), at most the model's offscreen buffer (1920)",
    )
    p.add_argument(
        "--height",
        type=int,
        default=480,
        help="frame height, pixels: even (H.264), at most the model's offscreen buffer (1080)",
    )
    p.add_argument("--camera", default="overview", help="camera name: overview or perspective")
    p.add_argument(
        "--quality",
        choices=("fast", "high"),
        default="fast",
        help="rendering quality: fast (CPU) or high (shadows, multisampling)",
    )
    p.add_argument(
        "--side-by-side",
        action="store_true",
        help="video: the same seed on a physical backend (--backend, else every physical "
        "backend: mujoco) and on the twin (kinematic), one panel each",
    )
    p.add_argument(
        "--viewer",
        action="store_true",
        help="show the episode live in MuJoCo's interactive viewer (needs a display; not "
        "with --video: record the video in a second run of the same seed)",
    )
    p.add_argument(
        "--viewer-speed",
        type=float,
        default=None,
        metavar="X",
        help="real-time factor of the viewer (default 1.0: one museum second per second); "
        "a large value such as 1000 runs as fast as the simulation goes",
    )
    return p


def _check(args: argparse.Namespace) -> Scenario:
    """Everything about the command line that can be known without running: ConfigError."""
    if args.steps is not None:
        check_steps(args.steps, "--steps")
    if args.seed < 0:
        raise ConfigError(f"--seed: must be a non-negative integer, got {args.seed}")
    for name in ("video_fps", "video_every", "width", "height"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')}: must be a positive integer")
    if args.video_fps > MAX_VIDEO_FPS:
        raise ConfigError(f"--video-fps: at most {MAX_VIDEO_FPS}, got {args.video_fps}")
    if args.side_by_side and args.video is None:
        raise ConfigError("--side-by-side: needs --video")
    if args.viewer_speed is not None:
        if not args.viewer:
            raise ConfigError("--viewer-speed: needs --viewer")
        if not (math.isfinite(args.viewer_speed) and args.viewer_speed > 0):
            raise ConfigError(f"--viewer-speed: must be a positive number, got {args.viewer_speed}")
    if args.viewer and args.video is not None:
        raise ConfigError(
            "--viewer: not with --video; record the video in a second run of the same seed "
            "(runs are deterministic)"
        )
    if args.config is not None:
        sc = Scenario.from_toml(args.config, args.scenario, args.group)
    else:
        sc = Scenario.preset(args.scenario, args.group)
    check_mode(args.mode, sc)
    resolve_engine(args.mode, args.engine)  # "compiled" for a plug-in policy: refused here
    if args.video is not None:
        steps = args.steps or sc.steps
        frames = -(-steps // args.video_every)
        if frames > MAX_VIDEO_FRAMES:
            raise ConfigError(
                f"--video: {steps} steps, one frame every {args.video_every} steps, give "
                f"{frames} frames, more than {MAX_VIDEO_FRAMES}; raise --video-every"
            )
        from museum_mj.viz.episode_video import check_video_options

        try:
            check_video_options(
                sc,
                width=args.width,
                height=args.height,
                camera=args.camera,
                quality=args.quality,
                panels=len(side_by_side_backends(args.backend)) if args.side_by_side else 1,
            )
        except ValueError as err:
            raise ConfigError(f"--video: {err}") from None
    return sc


def side_by_side_backends(backend: str) -> list[str]:
    """The panels of `--side-by-side`, left to right: the physical `backend` beside the twin;
    with the twin chosen, every physical backend beside it. Chosen by capabilities
    (`museum_mj.sim.backend_table`), so a registered third backend takes its place."""
    twin = backend_table.twin()
    if backend_table.is_physical(backend):
        return [backend, twin]
    return [*backend_table.physical(), twin]


def run_name(args: argparse.Namespace, sc: Scenario) -> str:
    mode = args.mode.replace(":", "-")  # a user's package.module:Class, safe in a file name
    return f"{mode}_{sc.name}_{sc.group}_{args.backend}_seed{args.seed}"


def main(argv: list[str] | None = None) -> int:
    def body() -> int:
        args = build_parser().parse_args(argv)
        with backend_table.device(args.device):
            return _run(args, _check(args))

    return cli_main("museum_mj.run", body)


def _run(args: argparse.Namespace, sc: Scenario) -> int:
    steps = args.steps or sc.steps
    name = run_name(args, sc)
    files = {
        "trace": args.out / f"{name}.npz",
        "plot": args.out / f"{name}_weights.png",
        "summary": args.out / f"{name}.json",
        "results": args.out / "results.jsonl",
    }
    check_output_dir(args.out, "--out")
    for path in files.values():
        if path.is_dir():
            raise UsageError(f"--out: {path} is a directory, in the way of an output file")
    video_path = None
    if args.video is not None:
        video_path = Path(args.video) if args.video else args.out / f"{name}.mp4"
        check_output_file(video_path, "--video")
        from museum_mj import gl

        try:
            gl.select_backend()
        except gl.RenderUnavailable as err:
            raise ConfigError(f"--video: {err}") from None

    viewer = _open_viewer(args, sc) if args.viewer else None
    try:
        results, recordings = _episodes(args, sc, steps, video_path, viewer)
    finally:
        if viewer is not None:
            viewer.close()
    result = results[args.backend]
    if video_path is not None:
        _write_video(video_path, sc, args, {b: recordings[b].frames for b in results})
        result.video = str(video_path)

    summary = result.summary()
    if args.side_by_side:
        summary["side_by_side"] = {b: r.summary() for b, r in results.items()}
    from museum_mj.lab.report import plot_trace

    with writing(files["trace"]):
        _save_trace(files["trace"], result)
    with writing(files["plot"]):
        plot_trace(result.weight_trace, sc.control_dt, name, files["plot"])
    with writing(files["summary"]):
        write_atomic(files["summary"], json.dumps(summary, indent=2))
    with writing(files["results"]):  # last: a row always has its run's files beside it
        append_jsonl(files["results"], summary)
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_summary(summary))
    return 0


def _open_viewer(args: argparse.Namespace, sc: Scenario) -> Any:
    """The live viewer's window, or ConfigError (one line) when it cannot open."""
    from museum_mj.viz.live import LiveViewer, ViewerUnavailable, check_display

    try:
        check_display()
        return LiveViewer(
            sc,
            mode=args.mode,
            backend=args.backend,
            speed=1.0 if args.viewer_speed is None else args.viewer_speed,
            camera=args.camera,
        )
    except (ViewerUnavailable, ValueError) as err:
        raise ConfigError(f"--viewer: {err}") from None


def _episodes(
    args: argparse.Namespace, sc: Scenario, steps: int, video_path: Path | None, viewer: Any
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run the episode (on every panel's backend with --side-by-side,
    `side_by_side_backends`): results and frame recorders."""
    from museum_mj.episode import run_episode
    from museum_mj.lab.progress import progress_bar
    from museum_mj.viz.episode_video import FrameRecorder

    backends = side_by_side_backends(args.backend) if args.side_by_side else [args.backend]
    results, recordings = {}, {}
    for backend in backends:
        recorder = FrameRecorder(args.video_every) if video_path else None
        with progress_bar(steps, f"{args.mode} {sc.name} {backend}", unit="step") as bar:

            def on_step(view: Any, recorder: FrameRecorder | None = recorder) -> None:
                bar.update(1)
                if recorder is not None:
                    recorder(view)
                if viewer is not None:
                    viewer(view)

            results[backend] = run_episode(
                sc,
                args.mode,
                backend,
                args.seed,
                steps,
                record_trace=True,
                on_step=on_step,
                engine=args.engine,
            )
        recordings[backend] = recorder
    return results, recordings


def _write_video(
    path: Path, sc: Scenario, args: argparse.Namespace, recordings: dict[str, list[Any]]
) -> None:
    from museum_mj import gl
    from museum_mj.viz.episode_video import write_episode_video

    try:
        with writing(path):
            write_episode_video(
                path,
                sc,
                recordings,
                mode=args.mode,
                fps=args.video_fps,
                width=args.width,
                height=args.height,
                camera=args.camera,
                quality=args.quality,
            )
    except gl.RenderUnavailable as err:
        raise ConfigError(f"--video: {err}") from None


def _save_trace(path: Path, result: Any) -> None:
    arrays = {"weight_trace": result.weight_trace, **result.arrays}
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)


def format_summary(s: dict[str, Any]) -> str:
    """The row `s` as `run` prints it: what ran, then every metric of `museum_mj.metric_table`
    the row holds, then the learned weights and the video."""
    lines = [
        f"{s['mode']} on {s['backend']} ({s['engine']} engine): scenario {s['scenario']} "
        f"({s['group']}), "
        f"seed {s['seed']}, "
        f"{s['steps']} steps of {s['control_dt'] * 1000:.0f} ms",
        *(f"  {m.label:<18}{m.run_line(s)}" for m in metric_table.metrics() if m.key in s),
    ]
    if s.get("learned_weights") is not None:
        for r, table in enumerate(s["learned_weights"]):
            lines.append(
                f"  robot {r} prefers   " + ", ".join(f"{k}: {v}" for k, v in table.items())
            )
        if s.get("weight_difference_11") is not None:
            draw = " (draw)" if s["draw_11"] else ""
            lines.append(f"  weight difference in (1, 1): {s['weight_difference_11']:+.1f}{draw}")
    if s.get("video"):
        lines.append(f"  video             {s['video']}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
