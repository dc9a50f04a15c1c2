"""python -m museum_mj.run: one episode of the museum, its metrics, optionally its video.

    python -m museum_mj.run --mode learning --video
    python -m museum_mj.run --mode apf --scenario 3t3r --group heterogeneous --backend kinematic \
        --steps 5000 --seed 3 --json

Results are appended to OUT/results.jsonl (one JSON line per run, flushed); the run's full
summary goes to OUT/<run name>.json, its learning trace (weights over time, final state-action
values) to OUT/<run name>.npz, each written to a temporary file and renamed, and a plot of the
weights over time to OUT/<run name>_weights.png. Bad arguments: exit code 2 and one line on
standard error.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from museum_mj.control.weighting import MODES, policy_class
from museum_mj.lab.store import append_jsonl, write_atomic
from museum_mj.sim.backends import BACKENDS, SimulationDiverged
from museum_mj.sim.scenario import GROUPS, PRESETS, ConfigError, Scenario

DEFAULT_VIDEO_EVERY = 10  # 20000 steps -> 2000 frames -> 67 s at 30 frames/s (9.6x real time)


class UsageError(Exception):
    """A bad command line; reported in one line with exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m museum_mj.run", description=__doc__.split("\n")[0])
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
        "--steps",
        type=int,
        default=None,
        help="control steps (default: the scenario's, the paper's 20000)",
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
    p.add_argument("--video-fps", type=int, default=30, help="frames per second of the video")
    p.add_argument(
        "--video-every",
        type=int,
        default=DEFAULT_VIDEO_EVERY,
        metavar="K",
        help="one frame every K control steps",
    )
    p.add_argument("--width", type=int, default=640, help="frame width, pixels")
    p.add_argument("--height", type=int, default=480, help="frame height, pixels")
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
        help="video: the mujoco and kinematic runs of the same seed as two panels",
    )
    return p


def _check(args: argparse.Namespace) -> Scenario:
    policy_class(args.mode)  # an unknown mode or a user class that does not import: fail now
    if args.steps is not None and args.steps < 1:
        raise ConfigError(f"--steps: must be a positive integer, got {args.steps}")
    if args.seed < 0:
        raise ConfigError(f"--seed: must be a non-negative integer, got {args.seed}")
    for name in ("video_fps", "video_every", "width", "height"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')}: must be a positive integer")
    if args.side_by_side and args.video is None:
        raise ConfigError("--side-by-side: needs --video")
    if args.config is not None:
        return Scenario.from_toml(args.config, args.scenario, args.group)
    return Scenario.preset(args.scenario, args.group)


def run_name(args: argparse.Namespace, sc: Scenario) -> str:
    mode = args.mode.replace(":", "-")  # a user's package.module:Class, safe in a file name
    return f"{mode}_{sc.name}_{sc.group}_{args.backend}_seed{args.seed}"


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        sc = _check(args)
        return _run(args, sc)
    except (UsageError, ConfigError) as err:
        print(f"museum_mj.run: error: {err}", file=sys.stderr)
        return 2
    except SimulationDiverged as err:
        print(f"museum_mj.run: simulation diverged: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("museum_mj.run: interrupted", file=sys.stderr)
        return 130


def _run(args: argparse.Namespace, sc: Scenario) -> int:
    from museum_mj.episode import run_episode
    from museum_mj.lab.progress import progress_bar

    steps = args.steps or sc.steps
    name = run_name(args, sc)
    video_path = None
    if args.video is not None:
        from museum_mj.viz import gl

        try:
            gl.select_backend()
        except gl.RenderUnavailable as err:
            raise ConfigError(f"--video: {err}") from None
        video_path = Path(args.video) if args.video else args.out / f"{name}.mp4"
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out: cannot create {args.out}: {err}") from None

    backends = ["mujoco", "kinematic"] if args.side_by_side else [args.backend]
    results, recordings = {}, {}
    for backend in backends:
        recorder = _Recorder(args.video_every) if video_path else None
        with progress_bar(steps, f"{args.mode} {sc.name} {backend}") as bar:

            def on_step(view: Any, recorder: _Recorder | None = recorder) -> None:
                bar.update(1)
                if recorder is not None:
                    recorder(view)

            results[backend] = run_episode(
                sc, args.mode, backend, args.seed, steps, record_trace=True, on_step=on_step
            )
        recordings[backend] = recorder
    result = results[args.backend]
    if video_path is not None:
        from museum_mj.viz.episode_video import write_episode_video

        write_episode_video(video_path, sc, args, {b: recordings[b].frames for b in backends})
        result.video = str(video_path)

    summary = result.summary()
    if args.side_by_side:
        summary["side_by_side"] = {b: results[b].summary() for b in backends}
    append_jsonl(args.out / "results.jsonl", summary)
    write_atomic(args.out / f"{name}.json", json.dumps(summary, indent=2))
    _save_trace(args.out / f"{name}.npz", result)
    from museum_mj.lab.report import plot_trace

    plot_trace(result.weight_trace, sc.control_dt, name, args.out / f"{name}_weights.png")
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_summary(summary))
    return 0


class _Recorder:
    """Keeps every K-th step's state (poses, targets, weights, observers) of episode 0."""

    def __init__(self, every: int):
        self.every = every
        self.frames: list[dict[str, Any]] = []

    def __call__(self, view: Any) -> None:
        if view.step % self.every == 0:
            self.frames.append(
                {
                    "time": view.time,
                    "poses": view.robot_poses[0].copy(),
                    "targets": view.target_positions[0].copy(),
                    "weights": view.weights[0].copy(),
                    "observers": view.observers[0].copy(),
                }
            )


def _save_trace(path: Path, result: Any) -> None:
    arrays = {"weight_trace": result.weight_trace, **result.arrays}
    tmp = path.with_suffix(".npz.part")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    tmp.replace(path)


def format_summary(s: dict[str, Any]) -> str:
    lines = [
        f"{s['mode']} on {s['backend']}: scenario {s['scenario']} ({s['group']}), "
        f"seed {s['seed']}, "
        f"{s['steps']} steps of {s['control_dt'] * 1000:.0f} ms",
        f"  waste time        {s['waste_time_s']:.1f} s ({s['waste_steps']} steps, "
        f"{100 * s['waste_steps'] / s['steps']:.1f} %)",
        f"  targets observed  {s['mean_targets_observed']:.3f} "
        f"({100 * s['targets_observed_fraction']:.1f} %)",
        f"  free robots       {s['mean_free_robots']:.3f}",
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
