"""An episode's video from its recorded states (any backend renders through the MuJoCo scene).

The episode loop records every K-th step's poses, targets, weights and observers; the frames
are rendered afterwards, so physics and kinematic runs of one seed can share a video as two
panels (`--side-by-side`).
"""

from __future__ import annotations

import argparse
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from museum_mj.sim.scenario import Scenario
from museum_mj.sim.world import compile_world
from museum_mj.viz.render import MuseumRenderer
from museum_mj.viz.video import VideoWriter, side_by_side


def overlay_lines(state: dict[str, Any], mode: str, backend: str) -> list[str]:
    weights = "  ".join(f"r{i}: w={w:.2f}" for i, w in enumerate(state["weights"]))
    waste = int((state["observers"] >= 2).sum())
    return [
        f"t = {state['time']:7.1f} s   {mode}   {backend}",
        weights + (f"   WASTE x{waste}" if waste else ""),
    ]


def write_episode_video(
    path: Path, sc: Scenario, args: argparse.Namespace, recordings: dict[str, list[dict[str, Any]]]
) -> None:
    """Render and encode the recorded states of one or two backends into an MP4 at `path`."""
    model, index = compile_world(sc)
    n_frames = min(len(frames) for frames in recordings.values())
    path.parent.mkdir(parents=True, exist_ok=True)
    with ExitStack() as stack:
        # side by side: each panel at the full frame size, so the museum keeps its scale
        renderers = {
            b: stack.enter_context(
                MuseumRenderer(
                    model,
                    index,
                    sc,
                    width=args.width,
                    height=args.height,
                    camera=args.camera,
                    quality=args.quality,
                )
            )
            for b in recordings
        }
        writer = stack.enter_context(VideoWriter(str(path), fps=args.video_fps))
        for k in range(n_frames):
            panels = [
                renderers[b].frame(
                    s["poses"],
                    s["targets"],
                    s["weights"],
                    s["observers"],
                    overlay_lines(s, args.mode, b),
                )
                for b, s in ((b, frames[k]) for b, frames in recordings.items())
            ]
            writer.append(panels[0] if len(panels) == 1 else side_by_side(*panels))
