"""MP4 (H.264) writing through imageio's ffmpeg, and side-by-side composition of frames.

Frame size: H.264 in yuv420p (the pixel format every player takes) needs even sides, so odd
sides are rejected. imageio would rescale any side that is not a multiple of its
`macro_block_size` (16 by default) with a warning; VideoWriter instead uses the largest of
16, 8, 4, 2 that divides both sides, so frames are never rescaled. Sides that are multiples
of 16 (640x480, 1280x720, 1280x480 side by side) fill whole macroblocks; other even sides are
padded by the encoder itself and play everywhere as well.

Errors: ffmpeg runs with its console log off (imageio lets it inherit standard error, where a
full disk printed eight lines of its own) and its errors go to a log file in the temporary
folder (ffmpeg's FFREPORT); a failed encoding raises one OSError whose message is ffmpeg's
first error line, e.g. "the encoder (ffmpeg) failed: Error submitting a packet to the muxer:
No space left on device".
"""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType

import imageio.v3
import imageio_ffmpeg
import numpy as np

from museum_mj.atomic import atomic_path

DEFAULT_CRF = 23  # libx264's default quality: visually clean for flat-coloured scenes


def macro_block_size(width: int, height: int) -> int:
    """The largest of 16, 8, 4, 2 dividing both sides (pixels); ValueError on an odd side."""
    if width % 2 or height % 2:
        raise ValueError(f"frame size {width}x{height}: H.264 (yuv420p) needs even sides")
    return next(b for b in (16, 8, 4, 2) if width % b == 0 and height % b == 0)


class VideoWriter:
    """Write frames to an MP4 file; the file appears under its name only when complete.

    Frames go to a temporary file beside `path` (`museum_mj.atomic.atomic_path`); a normal
    `close()` (or leaving the with-block normally) renames it to `path`. On an exception inside
    the with-block, or `abort()`, the temporary file is deleted, so nothing that looks like a
    whole video is left behind.

    Args:
        path: the .mp4 file to write; its folder is created if missing. ValueError if it is
            an existing directory.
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
        if self.path.is_dir():
            raise ValueError(f"path: {self.path} is a directory, not a video file name")
        self.fps, self.crf, self.preset = fps, crf, preset
        self.frames = 0
        self._size: tuple[int, int] | None = None  # (height, width) of the first frame
        self._writer = None
        self._target: contextlib.AbstractContextManager[Path] | None = None  # atomic_path
        self._tmp: Path | None = None  # the temporary file it yields
        self._log: Path | None = None  # ffmpeg's error log (FFREPORT)
        self._closed = False

    def append(self, frame: np.ndarray) -> None:
        """Add one (H, W, 3) uint8 RGB frame; every frame must have the first one's size."""
        if self._closed:
            raise ValueError(f"VideoWriter: {self.path} is already closed")
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"frame: expected (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
        first = self._size is None
        if first:
            self._open(frame.shape[1], frame.shape[0])
        elif frame.shape[:2] != self._size:
            raise ValueError(
                f"frame: size {frame.shape[:2]} differs from the first frame's "
                f"{self._size} (height, width)"
            )
        try:
            # ffmpeg starts with the first frame: that is when it reads FFREPORT
            with _report_to(self._log) if first else contextlib.nullcontext():
                self._writer.append_data(frame)
        except OSError:  # ffmpeg is gone (imageio's message: a broken pipe and ffmpeg's command)
            raise OSError(self._failure(f"stopped after {self.frames} frames")) from None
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
            # imageio does not look at ffmpeg's exit status: an encoder killed or out of disk
            # space leaves a file without its index, or short of frames, and no error.
            found = encoded_frames(self._tmp)
            if found != self.frames:
                raise OSError(
                    self._failure(f"{found} of {self.frames} frames in the file (disk full?)")
                )
        except BaseException as err:
            self._target.__exit__(type(err), err, err.__traceback__)
            raise
        finally:
            self._drop_log()
        self._target.__exit__(None, None, None)  # fsync, rename

    def abort(self) -> None:
        """Stop writing and delete the temporary file; `path` is left untouched."""
        self._closed = True
        try:
            if self._writer is not None:
                self._writer.close()
        finally:
            self._drop_log()
            if self._target is not None:
                with contextlib.suppress(_Aborted):
                    self._target.__exit__(_Aborted, _Aborted(), None)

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
        try:
            handle, log = tempfile.mkstemp(prefix="museum_mj_ffmpeg_", suffix=".log")
            os.close(handle)
            self._log = Path(log)
        except OSError:  # no room for the log either: the error line will be vaguer
            self._log = None
        target = atomic_path(self.path)
        tmp = target.__enter__()
        # What imageio.get_writer(format="FFMPEG") does, plus `extension`: the plugin takes
        # the format from the file name, which may not end in .mp4, and ffmpeg needs the
        # container named.
        try:
            plugin = imageio.v3.imopen(
                str(tmp), "wI", plugin="FFMPEG", extension=".mp4", legacy_mode=True
            )
            self._writer = plugin.legacy_get_writer(
                fps=self.fps,
                codec="libx264",
                pixelformat="yuv420p",
                macro_block_size=block,
                quality=None,
                ffmpeg_log_level="quiet",
                output_params=["-preset", self.preset, "-crf", str(self.crf), "-f", "mp4"],
            )
        except BaseException as err:
            self._drop_log()
            target.__exit__(type(err), err, err.__traceback__)
            raise
        self._target, self._tmp = target, tmp
        self._size = (height, width)

    def _failure(self, fallback: str) -> str:
        """One line on a failed encoding: ffmpeg's first error, else `fallback`."""
        lines = []
        with contextlib.suppress(OSError, TypeError):  # TypeError: no log (None)
            lines = self._log.read_text(errors="replace").splitlines()
        # the log begins with the command line; ffmpeg's messages start with "[where @ 0x..]"
        errors = [re.sub(r"^\[[^]]*\]\s*", "", line) for line in lines if line.startswith("[")]
        return f"the encoder (ffmpeg) failed: {errors[0].strip() if errors else fallback}"

    def _drop_log(self) -> None:
        if self._log is not None:
            self._log.unlink(missing_ok=True)
            self._log = None


@contextlib.contextmanager
def _report_to(log: Path | None) -> Iterator[None]:
    """Have ffmpeg processes started in the block write their errors to `log` (FFREPORT)."""
    if log is None:
        yield
        return
    imageio_ffmpeg.get_ffmpeg_exe()  # found (and cached) before: its check runs ffmpeg too
    escaped = re.sub(r"([\\:'])", r"\\\1", str(log)).replace("%", "%%")
    previous = os.environ.get("FFREPORT")
    os.environ["FFREPORT"] = f"file={escaped}:level=16"  # 16: errors
    try:
        yield
    finally:
        if previous is None:
            del os.environ["FFREPORT"]
        else:
            os.environ["FFREPORT"] = previous


def encoded_frames(path: str | os.PathLike[str]) -> int:
    """The number of video frames in the file at `path`, 0 if ffmpeg cannot read it.

    The packets are counted, not decoded: about 30 ms for 2000 frames of 640x480.
    """
    run = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-i", str(path)]
        + ["-map", "0:v:0", "-c", "copy", "-f", "null", "-"],
        capture_output=True,
        text=True,
        errors="replace",
    )
    counts = re.findall(r"frame=\s*(\d+)", run.stderr)
    return int(counts[-1]) if run.returncode == 0 and counts else 0


class _Aborted(Exception):
    """Thrown into the temporary file's context so that it is deleted, not renamed."""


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
