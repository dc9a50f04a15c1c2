"""Every file the tools write appears whole or not at all: a temporary name, then a rename.

    with atomic_path(out / "figure.png") as tmp:
        fig.savefig(tmp)           # any writer that takes a path
    write_atomic(out / "summary.json", text)

The temporary file sits beside the target (same file system, so the rename is atomic) under
a name ending in `.part` and keeping the target's suffix (writers such as matplotlib and
imageio choose the format from it). If the writer fails or is interrupted, the temporary file
is removed and the target is untouched. An OSError on the way (a full disk, often raised by a
flush with no file name at all) names the target as its `filename`, so that the one-line
error says which output could not be written. A target that exists and is not a regular
file (a folder, a device such as /dev/full, a pipe) is refused (FileExistsError) rather than
replaced by the rename.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it is renamed over `path`."""
    path = Path(path)
    if path.exists() and not path.is_file():  # a rename would replace a device or a pipe
        raise FileExistsError(errno.EEXIST, "exists and is not a regular file", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.part{path.suffix}")
    try:
        yield tmp
        with open(tmp, "rb+") as f:  # on disk before the rename makes it visible
            os.fsync(f.fileno())
        tmp.replace(path)
    except OSError as err:
        if err.errno is not None:  # else the message has no file name to replace
            err.filename, err.filename2 = str(path), None  # the target, not `tmp` or nothing
        raise
    finally:
        tmp.unlink(missing_ok=True)


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write text (UTF-8) or bytes to `path` through a temporary file and a rename."""
    with atomic_path(path) as tmp:
        if isinstance(data, str):
            tmp.write_text(data, encoding="utf-8")
        else:
            tmp.write_bytes(data)
