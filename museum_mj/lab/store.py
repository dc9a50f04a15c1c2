"""Results on disk: nothing already written is lost.

Rows are appended to a JSON-lines file and flushed one by one; whole files (summaries) are
written to a temporary file beside the target and renamed over it, so a reader never sees a
half-written file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from museum_mj.lab.atomic import write_atomic

__all__ = ["append_jsonl", "read_jsonl", "write_atomic"]


def append_jsonl(path: Path, row: dict[str, Any]) -> None:
    """Append one JSON object as a line, flushed to disk."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(row) + "\n")
        f.flush()
        os.fsync(f.fileno())


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """All complete rows of a JSON-lines file (a torn last line is skipped)."""
    if not path.exists():
        return []
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows
