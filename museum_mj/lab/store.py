"""Results on disk: nothing already written is lost, nothing is mixed, nothing is doubled.

- Rows are appended to a JSON-lines file and flushed one by one (`append_jsonl`).
- `read_rows` refuses a file that holds anything but result rows (a line that is not a JSON
  object with the row keys, bytes that are not UTF-8), naming the line; a torn last line (a
  kill mid-write) is reported separately.
- `repair_torn_tail` cuts a torn last line off before anything is appended, keeping it in a
  side file `<name>.torn`, so the next row is not glued onto it.
- `folder_lock` holds an exclusive lock on an output folder (flock, released by the kernel
  when the process dies, even by SIGKILL): a second writer is refused, not interleaved.
- Whole files are written atomically (`museum_mj.atomic`).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from museum_mj.atomic import write_atomic
from museum_mj.sim.scenario import ConfigError

__all__ = [
    "ROW_KEYS",
    "FolderLocked",
    "append_jsonl",
    "folder_lock",
    "read_jsonl",
    "read_rows",
    "repair_torn_tail",
    "write_atomic",
]

# Keys every result row has (museum_mj.episode.EpisodeResult.summary).
ROW_KEYS = ("mode", "backend", "scenario", "group", "seed", "steps", "waste_time_s")


class FolderLocked(ConfigError):
    """Another process holds the folder's lock."""


def append_jsonl(path: Path, row: dict[str, Any]) -> None:
    """Append one JSON object as a line, flushed to disk."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(row) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _split(path: Path) -> tuple[list[bytes], bytes]:
    """The complete lines of a file and its torn tail (b'' if it ends with a newline)."""
    data = path.read_bytes() if path.exists() else b""
    head, sep, tail = data.rpartition(b"\n")
    lines = (head + sep).splitlines() if sep else []
    return lines, tail


def read_rows(path: Path, keys: tuple[str, ...] = ROW_KEYS) -> tuple[list[dict[str, Any]], bool]:
    """(rows, torn): every complete row, and whether a torn last line follows them.

    Raises ConfigError naming the first line that is not a result row.
    """
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder, not a results file")
    try:
        lines, tail = _split(path)
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err}") from None
    rows = []
    for n, raw in enumerate(lines, 1):
        if not raw.strip():
            continue
        try:
            row = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise ConfigError(f"{path} line {n}: not a JSON result row: {raw[:60]!r}") from None
        if not isinstance(row, dict) or any(k not in row for k in keys):
            missing = [k for k in keys if not isinstance(row, dict) or k not in row]
            raise ConfigError(f"{path} line {n}: not a result row (missing {missing})")
        rows.append(row)
    return rows, bool(tail.strip())


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """All complete rows of a results file (a torn last line is left out); see `read_rows`."""
    return read_rows(path)[0]


def repair_torn_tail(path: Path) -> int:
    """Cut a torn last line off `path`, appending it to `<path>.torn`; returns its bytes."""
    if not path.exists():
        return 0
    lines, tail = _split(path)
    if not tail:
        return 0
    side = path.with_name(path.name + ".torn")
    with open(side, "ab") as f:
        f.write(tail + b"\n")
        f.flush()
        os.fsync(f.fileno())
    with open(path, "r+b") as f:
        f.truncate(sum(len(line) + 1 for line in lines))
        os.fsync(f.fileno())
    return len(tail)


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold `folder/.lock` exclusively for the block; FolderLocked if another process has it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ConfigError(f"--out: {folder} is not a folder") from None
    except OSError as err:
        raise ConfigError(f"--out: cannot use {folder}: {err.strerror}") from None
    if not folder.is_dir():
        raise ConfigError(f"--out: {folder} is not a folder")
    with open(folder / ".lock", "a+", encoding="utf-8") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise FolderLocked(
                f"--out: {folder} is in use by another sweep ({holder}); wait for it or "
                "choose another --out"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()}\n")
        handle.flush()
        try:
            yield
        finally:
            handle.seek(0)
            handle.truncate()
            fcntl.flock(handle, fcntl.LOCK_UN)
