"""MP4 (H.264) writing through imageio's ffmpeg, and side-by-side composition of frames.

Frame size: H.264 in yuv420p (the pixel format every player takes) needs even sides, so odd
sides are rejected. imageio would rescale any side that is not a multiple of its
`macro_block_size` (16 by default) with a warning; VideoWriter instead uses the largest of
16, 8, 4, 2 that divides both sides, so frames are never rescaled. Sides that are multiples
of 16 (640x480, 1280x720, 1280x480 side by side) fill whole macroblocks; other even sides are
padded by the encoder itself and play everywhere as well.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType

import imageio.v3
import numpy as np

DEFAULT_CRF = 23  # libx264's default quality: visually clean for flat-coloured scenes


def macro_block_size(width: int, height: int) -> int:
    """The largest of 16, 8, 4, 2 dividing both sides (pixels); ValueError on an odd side."""
    if width % 2 or height % 2:
        raise ValueError(f"frame size {width}x{height}: H.264 (yuv420p) needs even sides")
    return next(b for b in (16, 8, 4, 2) if width % b == 0 and height % b == 0)


class VideoWriter:
    """Write frames to an MP4 file; the file appears under its name only when complete.

    Frames go to `path + ".part"`; a normal `close()` (or leaving the with-block normally)
    renames it to `path`. On an exception inside the with-block, or `abort()`, the part file
    is deleted, so nothing that looks like a whole video is left behind.

    Args:
        path: the .mp4 file to write; its folder is created if missing.
        fps: frames per second of the video.
        crf: libx264 constant rate factor, 0 (lossless) to 51 (worst).
        preset: libx264 speed preset; "ultrafast" keeps encoding several times faster than
            rendering on a 2-core CPU.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        fps: float = 30,
        crf: int = DEFAULT_CRF,
        preset: str = "ultrafast",
    ):
        if not fps > 0:
            raise ValueError(f"fps: must be positive, got {fps!r}")
        if not 0 <= crf <= 51:
            raise ValueError(f"crf: must lie in [0, 51], got {crf!r}")
        self.path = Path(path)
        self.part = Path(f"{self.path}.part")
        self.fps, self.crf, self.preset = fps, crf, preset
        self.frames = 0
        self._size: tuple[int, int] | None = None  # (height, width) of the first frame
        self._writer = None
        self._closed = False

    def append(self, frame: np.ndarray) -> None:
        """Add one (H, W, 3) uint8 RGB frame; every frame must have the first one's size."""
        if self._closed:
            raise ValueError(f"VideoWriter: {self.path} is already closed")
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"frame: expected (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
        if self._size is None:
            self._open(frame.shape[1], frame.shape[0])
        elif frame.shape[:2] != self._size:
            raise ValueError(
                f"frame: size {frame.shape[:2]} differs from the first frame's "
                f"{self._size} (height, width)"
            )
        self._writer.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        """Finish the file and move it to `path`. ValueError if no frame was appended."""
        if self._closed:
            return
        self._closed = True
        if self._writer is None:
            raise ValueError(f"VideoWriter: no frames were appended; {self.path} not written")
        try:
            self._writer.close()
        except BaseException:
            self.part.unlink(missing_ok=True)
            raise
        os.replace(self.part, self.path)

    def abort(self) -> None:
        """Stop writing and delete the part file; `path` is left untouched."""
        self._closed = True
        try:
            if self._writer is not None:
                self._writer.close()
        finally:
            self.part.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def _open(self, width: int, height: int) -> None:
        block = macro_block_size(width, height)
        self.part.parent.mkdir(parents=True, exist_ok=True)
        # What imageio.get_writer(format="FFMPEG") does, plus `extension`: the plugin refuses
        # a file whose suffix (.part) it does not know, and ffmpeg needs the container named.
        plugin = imageio.v3.imopen(
            str(self.part), "wI", plugin="FFMPEG", extension=".mp4", legacy_mode=True
        )
        self._writer = plugin.legacy_get_writer(
            fps=self.fps,
            codec="libx264",
            pixelformat="yuv420p",
            macro_block_size=block,
            quality=None,
            ffmpeg_log_level="error",
            output_params=["-preset", self.preset, "-crf", str(self.crf), "-f", "mp4"],
        )
        self._size = (height, width)


def side_by_side(
    left: np.ndarray,
    right: np.ndarray,
    separator: int = 4,
    colour: tuple[int, int, int] = (255, 255, 255),
) -> np.ndarray:
    """Two (H, W, 3) uint8 frames next to each other, with a vertical separator line.

    The separator (`separator` pixels wide, RGB `colour`) is painted over the innermost
    columns of the two frames rather than added between them, so two 640x480 frames give
    1280x480, still a multiple of 16 for H.264.
    """
    a, b = np.asarray(left), np.asarray(right)
    for name, f in (("left", a), ("right", b)):
        if f.ndim != 3 or f.shape[2] != 3 or f.dtype != np.uint8:
            raise ValueError(f"{name}: expected (H, W, 3) uint8, got {f.shape} {f.dtype}")
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"side_by_side: heights differ ({a.shape[0]} vs {b.shape[0]})")
    out = np.concatenate([a, b], axis=1)
    half = separator // 2
    lo, hi = max(0, a.shape[1] - half), min(out.shape[1], a.shape[1] + separator - half)
    out[:, lo:hi] = colour
    return out
