"""Results on disk: nothing already written is lost, nothing is mixed, nothing is doubled.

- Rows are appended to a JSON-lines file and flushed one by one (`append_jsonl`).
- `read_rows` refuses a file that holds anything but result rows (a line that is not a JSON
  object with the row keys, bytes that are not UTF-8), naming the line; a torn last line (a
  kill mid-write) is reported separately.
- `repair_torn_tail` cuts a torn last line off before anything is appended, keeping it in a
  side file `<name>.torn`, so the next row is not glued onto it.
  Every row is checked against `museum_mj.lab.schema` there, once, so no consumer meets a
  string for a number or a name that could become a path; a row without `engine` (written
  before the compiled engine) is given "reference" there, so every consumer sees one.
- `folder_rules` holds the rules of a results folder, the same for the sweep that resumes it
  and the report that reads it: one grid, one museum_mj version, one configuration per name,
  one row per episode (`row_key`: of one engine; rows of the compiled and the reference engine
  are different episodes, like rows of two backends), rows that match configs.json
  (`read_manifest`).
- `folder_lock` holds an exclusive lock on an output folder (flock, released by the kernel
  when the process dies, even by SIGKILL): a second writer is refused, not interleaved.
- Whole files are written atomically (`museum_mj.atomic`); `inside` checks that a path
  derived from data lies inside the folder it is written to.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NoReturn

from museum_mj.atomic import write_atomic
from museum_mj.lab.schema import ENGINE_OF_OLD_ROWS, manifest_problem, row_problem
from museum_mj.sim.scenario import ConfigError

__all__ = [
    "ROW_KEYS",
    "FolderLocked",
    "Rows",
    "append_jsonl",
    "folder_rules",
    "config_id",
    "folder_lock",
    "inside",
    "read_jsonl",
    "read_manifest",
    "read_rows",
    "repair_torn_tail",
    "row_key",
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


class Rows(list[dict[str, Any]]):
    """The rows of a results file, with `lines`: the line number of each row in the file."""

    lines: list[int]


def read_rows(path: Path, keys: tuple[str, ...] = ROW_KEYS) -> tuple[Rows, bool]:
    """(rows, torn): every complete row, and whether a torn last line follows them.

    Raises ConfigError naming the first line that is not a result row, or the line and key
    of the first row that breaks `museum_mj.lab.schema` (a mistyped or unsafe value). A row
    without `engine` comes back with `engine = "reference"` (`ENGINE_OF_OLD_ROWS`).
    """
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder, not a results file")
    try:
        lines, tail = _split(path)
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err}") from None
    rows = Rows()
    rows.lines = []
    for n, raw in enumerate(lines, 1):
        if not raw.strip():
            continue
        try:
            row = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError):  # ValueError: bad JSON
            raise ConfigError(f"{path} line {n}: not a JSON result row: {raw[:60]!r}") from None
        if not isinstance(row, dict) or any(k not in row for k in keys):
            missing = [k for k in keys if not isinstance(row, dict) or k not in row]
            raise ConfigError(f"{path} line {n}: not a result row (missing {missing})")
        problem = row_problem(row)
        if problem is not None:
            raise ConfigError(f"{path} line {n}: {problem}")
        row.setdefault("engine", ENGINE_OF_OLD_ROWS)
        rows.append(row)
        rows.lines.append(n)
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
    side = inside(path.parent, path.with_name(path.name + ".torn"))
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
    with open(inside(folder, folder / ".lock"), "a+", encoding="utf-8") as handle:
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


def inside(folder: Path, path: Path) -> Path:
    """`path`, once checked to lie inside `folder` with '..' and symbolic links resolved.

    Every file the sweep and the report write goes through here: a name or a link that
    comes from a results folder must not place a file anywhere else. ConfigError otherwise.
    """
    base, target = folder.resolve(), path.resolve()
    if target == base or not target.is_relative_to(base):
        raise ConfigError(f"{path}: would be written outside {folder} (to {target}); refused")
    return path


def read_manifest(path: Path) -> dict[str, Any]:
    """A folder's configs.json (fingerprint -> configuration), {} if there is none.

    Raises ConfigError naming the file and the key that is not as the sweep writes it.
    """
    if not path.exists():
        return {}
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as err:
        raise ConfigError(f"{path}: unreadable: {err}") from None
    problem = manifest_problem(manifest)
    if problem is not None:
        raise ConfigError(f"{path}: {problem}")
    return manifest


def config_id(row: dict[str, Any]) -> str:
    """The configuration a row was made under: its fingerprint; for a row of museum_mj 0.1,
    which carries none, its scenario, group and steps."""
    fp = row.get("fingerprint")
    return fp if fp is not None else f"{row['scenario']}:{row['group']}:{row['steps']}"


def row_key(row: dict[str, Any]) -> tuple[Any, ...]:
    """What identifies an episode: (configuration, mode, backend, engine, seed, steps).

    The engine is part of it (a row from `read_rows` always has one): a compiled row and a
    reference row of one seed are two episodes, neither stands in for the other."""
    return (config_id(row), row["mode"], row["backend"], row["engine"], row["seed"], row["steps"])


def _label(row: dict[str, Any]) -> tuple[str, str, str, int]:
    return (row.get("variant", "default"), row["scenario"], row["group"], row["steps"])


def _named(label: tuple[Any, ...]) -> str:
    return f"variant {label[0]!r} {label[1]} {label[2]} {label[3]} steps"


def _shape(row: dict[str, Any]) -> tuple[Any, ...]:
    """What rows of one configuration, mode and backend share: the control step and the
    layout of the learning trace (window, windows, actions)."""
    trace = row.get("trace_11")
    if not trace:
        return (row.get("control_dt"),)
    counts = trace["action_counts"]
    actions = len(counts[0]) if counts else 0
    return (row.get("control_dt"), trace["window_steps"], len(counts), actions)


def folder_rules(
    rows: list[dict[str, Any]],
    manifest: dict[str, Any],
    where: str,
    *,
    grid: str | None = None,
    version: str | None = None,
    allow_versions: bool = False,
    advice: str = "",
) -> None:
    """The rules of a results folder; ConfigError "<where> <what is wrong><advice>" for the
    first rule broken, naming the line.

    - One grid: every row names the same grid (`grid`, for the sweep, which then also refuses
      rows without a fingerprint: they are museum_mj 0.1's).
    - One museum_mj version: `version` (the sweep's own, the version its new rows carry), or
      any single one, unless `allow_versions`: rows of two versions are never pooled, and a
      resume never counts another version's row as done.
    - One name per configuration and one configuration per name: a fingerprint has one
      (variant, scenario, group, steps), the one configs.json gives it when there is one.
    - Rows of one configuration, mode and backend agree on the control step and the layout
      of their learning trace.
    - One row per episode, (configuration, mode, backend, engine, seed, steps) (`row_key`): a
      duplicate is refused, not dropped, since which copy is the episode cannot be known.
    """
    lines = getattr(rows, "lines", None) or list(range(1, len(rows) + 1))

    def refuse(problem: str) -> NoReturn:
        raise ConfigError(f"{where} {problem}{advice}")

    if grid is not None and any("fingerprint" not in r for r in rows):
        refuse("holds rows without a configuration fingerprint (an older museum_mj)")
    grids = sorted({r["grid"] for r in rows if "grid" in r})  # museum_mj 0.1 wrote none
    if grid is not None and grids and grids != [grid]:
        refuse(f"holds rows of grid {next(g for g in grids if g != grid)!r}, not {grid!r}")
    if len(grids) > 1:
        refuse(f"holds rows of grids {grids[0]!r} and {grids[1]!r}; a folder holds one grid")
    versions = sorted({str(r.get("version", "before 0.2")) for r in rows})
    if version is not None and versions and versions != [version]:
        other = next(v for v in versions if v != version)
        refuse(f"holds rows of museum_mj {other}, this is {version}")
    if len(versions) > 1 and not allow_versions:
        refuse(
            f"holds rows of museum_mj {' and '.join(versions[:2])}; pass --allow-versions "
            "to pool them"
        )
    labels: dict[str, tuple[tuple[Any, ...], int]] = {}
    named: dict[tuple[Any, ...], str] = {}
    shapes: dict[tuple[str, str, str], tuple[Any, ...]] = {}
    seen: dict[tuple[Any, ...], int] = {}
    for n, row in zip(lines, rows, strict=True):
        cid, label = config_id(row), _label(row)
        if manifest and "fingerprint" in row:
            entry = manifest.get(cid)
            if entry is None:
                refuse(f"holds a row of another grid (line {n}: {cid} is not in configs.json)")
            made = (entry["variant"], entry["scenario"], entry["group"], entry["steps"])
            if made != label:
                refuse(
                    f"holds a mislabelled row (line {n}: configuration {cid} is {_named(made)} "
                    f"in configs.json, not {_named(label)})"
                )
        first = labels.setdefault(cid, (label, n))
        if first[0] != label:
            refuse(
                f"holds two labels of one configuration (lines {first[1]} and {n}: {cid} is "
                f"{_named(first[0])} and {_named(label)})"
            )
        if named.setdefault(label, cid) != cid:
            refuse(
                f"holds two configurations of one name (line {n}: {_named(label)} is "
                f"{named[label]} and {cid})"
            )
        cell = (cid, row["mode"], row["backend"])
        if shapes.setdefault(cell, _shape(row)) != _shape(row):
            refuse(f"holds rows of {' '.join(cell)} with another control_dt or trace_11 (line {n})")
        key = row_key(row)
        if key in seen:
            refuse(
                f"holds one episode twice (lines {seen[key]} and {n}: {cid} {row['mode']} "
                f"{row['backend']} {row['engine']} seed {row['seed']}, {row['steps']} steps), "
                "which a sweep never writes; keep one"
            )
        seen[key] = n
