"""Progress of long runs: a tqdm bar on a terminal, plain lines everywhere else.

On a terminal the bar is tqdm's (a well-kept library). Where standard error is not a terminal
(a pipe, a file, `nohup`, `ray job logs`) a redrawn bar would be a stream of carriage returns,
so `ProgressLines` writes one plain line per update instead, at most one per `LINE_EVERY_S`
seconds (a sweep updates once per batch), and a last one when the run ends:

    sweep paper episodes: 120/2400 episodes (5.0 %), 1.93 episodes/s, ETA 19 min 41 s

Runs shorter than `LINE_EVERY_S` print no line at all, so quick commands keep a clean stderr.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, TextIO

from tqdm import tqdm

LINE_EVERY_S = 10.0  # s between two progress lines off a terminal (and before the first)


def progress_bar(
    total: int,
    description: str,
    unit: str = "episode",
    *,
    file: TextIO | None = None,
    every_s: float = LINE_EVERY_S,
) -> tqdm | ProgressLines:
    """A progress display on `file` (standard error by default): counts `total` `unit`s.

    Args:
        total: how many units the run does (episodes for a sweep, control steps for a run).
        description: what runs, the start of each line.
        unit: the singular name of what is counted ("episode", "step").
        file: where to write; a terminal gets a tqdm bar, anything else `ProgressLines`.
        every_s: off a terminal, s between two lines (and before the first).
    Returns:
        An object with `update(n)`, a settable `unit`, used as a context manager.
    """
    stream = sys.stderr if file is None else file
    if _is_terminal(stream):
        return tqdm(
            total=total,
            desc=description,
            unit=unit,
            file=stream,
            mininterval=0.5,
            leave=False,
        )
    return ProgressLines(total, description, unit, stream, every_s)


class ProgressLines:
    """One line per update (done/total, rate, time left), at most one per `every_s` seconds.

    Args:
        total: units in the whole run.
        description: the start of each line.
        unit: the singular name of a unit; lines use the plural ("episodes").
        file: the stream written to (flushed after each line).
        every_s: s between two lines, and before the first; 0 writes every update.
    """

    def __init__(
        self, total: int, description: str, unit: str, file: TextIO, every_s: float
    ) -> None:
        self.total, self.description, self.unit = int(total), description, unit
        self.file, self.every_s = file, float(every_s)
        self.n = 0
        self._start = time.monotonic()
        self._last_line = self._start
        self._written_at = -1  # `n` at the last line written

    def update(self, n: int = 1) -> None:
        """Count `n` more units; write a line if `every_s` s passed since the last one."""
        self.n += int(n)
        now = time.monotonic()
        if now - self._last_line >= self.every_s:
            self._write(now)

    def close(self) -> None:
        """Write the last count, if lines were written and it has changed since."""
        if 0 <= self._written_at != self.n:
            self._write(time.monotonic())

    def line(self, now: float) -> str:
        """The progress line at monotonic time `now` (s)."""
        plural = self.unit if self.unit.endswith("s") else self.unit + "s"
        elapsed = max(now - self._start, 1e-9)
        rate = self.n / elapsed  # units per second
        text = f"{self.description}: {self.n}/{self.total} {plural}"
        if self.total > 0:
            text += f" ({100.0 * self.n / self.total:.1f} %)"
        text += f", {rate:.3g} {plural}/s"
        left = self.total - self.n
        if left > 0 and rate > 0:
            text += f", ETA {_duration(left / rate)}"
        elif left <= 0:
            text += f", done in {_duration(elapsed)}"
        return text

    def _write(self, now: float) -> None:
        self.file.write(self.line(now) + "\n")
        self.file.flush()
        self._last_line, self._written_at = now, self.n

    def __enter__(self) -> ProgressLines:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def _duration(seconds: float) -> str:
    """`seconds` as "1 h 02 min", "19 min 41 s" or "12 s"."""
    if not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600} h {s % 3600 // 60:02d} min"
    if s >= 60:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s} s"
