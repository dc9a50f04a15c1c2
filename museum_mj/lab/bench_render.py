"""The bench's rendering figure: step + render + encode frames/s on the mujoco backend."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from museum_mj.sim.scenario import Scenario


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
