"""Progress bars through tqdm (a well-kept library), shown only on a terminal."""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress_bar(total: int, description: str) -> tqdm:
    """A bar on standard error, disabled when it is not a terminal (CI, pipes, --json)."""
    return tqdm(
        total=total,
        desc=description,
        unit="step",
        file=sys.stderr,
        disable=not sys.stderr.isatty(),
        mininterval=0.5,
        leave=False,
    )
