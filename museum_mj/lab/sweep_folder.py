"""A sweep's output folder while the sweep runs: rows go into that very folder or nowhere, and
a refused sweep takes back what it created.

- `SweepFolder` holds the folder open. `museum_mj.lab.store.append_jsonl` creates a missing
  folder, and a sweep must not: a folder deleted (or moved, or replaced) while it runs would
  come back with rows and no manifest or lock. Rows are created relative to the open folder
  (a deleted folder takes no new file), after checking that the path still is that folder
  and still holds the lock file; otherwise OutputError (exit 1).
- `forget_created` removes the lock file, manifest and folder that a refused sweep created,
  so that a refusal (exit 2) leaves the folder as it found it.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Any

from museum_mj.lab.cli import OutputError, writing

MANIFEST = "configs.json"  # fingerprint -> the configuration it names


class SweepFolder:
    """The sweep's output folder `out`, held open (see the module docstring); `close()` it."""

    def __init__(self, out: Path):
        self.out = out
        self.fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        info = os.fstat(self.fd)
        self.identity = (info.st_dev, info.st_ino)
        self.appended = 0  # rows this sweep appended

    def check(self) -> None:
        """OutputError (exit 1) unless `out` is still the folder the sweep locked."""
        try:
            info = os.stat(self.out)
            same = (info.st_dev, info.st_ino) == self.identity
        except OSError:
            same = False
        if not same:
            raise OutputError(
                f"--out: {self.out} was deleted or replaced during the sweep; stopped "
                "without recreating it"
            )
        if not os.path.lexists(self.out / ".lock"):
            raise OutputError(f"--out: {self.out / '.lock'} was deleted during the sweep; stopped")

    def append(self, rows: list[dict[str, Any]]) -> None:
        """Append rows to results.jsonl, each flushed to disk (as `store.append_jsonl`)."""
        self.check()
        path = self.out / "results.jsonl"
        with writing(path):
            flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC
            fd = os.open("results.jsonl", flags, 0o666, dir_fd=self.fd)
            with open(fd, "a", encoding="utf-8") as f:
                for row in rows:
                    f.write(json.dumps(row) + "\n")
                    f.flush()
                    os.fsync(f.fileno())
                    self.appended += 1

    def close(self) -> None:
        os.close(self.fd)


def forget_created(out: Path, before: set[Path]) -> None:
    """Remove what this sweep created in `out` (lock, manifest, the folder itself): not
    `before`, the paths that were there already."""
    for path in (out / ".lock", out / MANIFEST):
        if path not in before:
            path.unlink(missing_ok=True)
    if out not in before:
        with contextlib.suppress(OSError):  # not empty: someone else's files are in it
            out.rmdir()
