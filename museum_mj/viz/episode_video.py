"""An episode's video from its recorded states (any backend renders through the MuJoCo scene).

A `FrameRecorder`, called after every control step of the episode loop, keeps every K-th
step's poses, targets, weights and observers; the frames are rendered afterwards, so physics
and kinematic runs of one seed can share a video as two panels (`--side-by-side`).
`check_video_options` tells before the episode whether the options can give a video.
"""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path
from typing import Any

from museum_mj.sim.scenario import Scenario
from museum_mj.sim.world import compile_world
from museum_mj.viz.render import MuseumRenderer, check_settings
from museum_mj.viz.video import VideoWriter, macro_block_size, side_by_side


class FrameRecorder:
    """Keeps the state of episode 0 (poses, targets, weights, observers) every K steps.

    Call it with each `museum_mj.episode.StepView`; `frames` holds one dict per recorded step,
    steps 0, K, 2K, ..., so an episode of N steps gives ceil(N / K) frames.
    """

    def __init__(self, every: int):
        if every < 1:
            raise ValueError(f"every: must be a positive number of steps, got {every!r}")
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


def overlay_lines(state: dict[str, Any], mode: str, backend: str) -> list[str]:
    weights = "  ".join(f"r{i}: w={w:.2f}" for i, w in enumerate(state["weights"]))
    waste = int((state["observers"] >= 2).sum())
    return [
        f"t = {state['time']:7.1f} s   {mode}   {backend}",
        weights + (f"   WASTE x{waste}" if waste else ""),
    ]


def check_video_options(
    sc: Scenario,
    *,
    width: int,
    height: int,
    camera: str,
    quality: str,
    panels: int = 1,
) -> None:
    """Raise ValueError (one line) if a video of `sc` cannot be made with these options.

    Checks, without a GL context: the frame size fits the compiled world's offscreen buffer,
    the camera exists, the quality is known, and the encoded frame (`panels` frames of
    `width` x `height` pixels side by side) has the even sides H.264 needs.
    """
    model, _ = compile_world(sc)
    check_settings(model, width, height, camera, quality)
    macro_block_size(panels * width, height)


def write_episode_video(
    path: Path,
    sc: Scenario,
    recordings: dict[str, list[dict[str, Any]]],
    *,
    mode: str,
    fps: float = 30,
    width: int = 640,
    height: int = 480,
    camera: str = "overview",
    quality: str = "fast",
) -> None:
    """Render and encode the recorded states of one or two backends into an MP4 at `path`.

    Args:
        recordings: backend name -> `FrameRecorder.frames`; two backends give two panels.
        mode: the weight policy's name, shown in the overlay.
        fps: frames per second of the video.
        width, height: size of each panel, pixels.
        camera, quality: see `museum_mj.viz.render.MuseumRenderer`.
    The file appears under `path` only once complete.
    """
    check_video_options(
        sc, width=width, height=height, camera=camera, quality=quality, panels=len(recordings)
    )
    model, index = compile_world(sc)
    n_frames = min(len(frames) for frames in recordings.values())
    with ExitStack() as stack:
        # side by side: each panel at the full frame size, so the museum keeps its scale
        renderers = {
            b: stack.enter_context(
                MuseumRenderer(
                    model, index, sc, width=width, height=height, camera=camera, quality=quality
                )
            )
            for b in recordings
        }
        writer = stack.enter_context(VideoWriter(path, fps=fps))
        for k in range(n_frames):
            panels = [
                renderers[b].frame(
                    s["poses"],
                    s["targets"],
                    s["weights"],
                    s["observers"],
                    overlay_lines(s, mode, b),
                )
                for b, s in ((b, frames[k]) for b, frames in recordings.items())
            ]
            writer.append(panels[0] if len(panels) == 1 else side_by_side(*panels))
