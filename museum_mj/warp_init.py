"""The one place that imports Warp, configured and initialised quietly: for the compiled
engine (`museum_mj.engine`, through `museum_mj.engine._warp`) and the MuJoCo Warp backend
(`museum_mj.sim.backends.mjwarp`), below both, as `museum_mj.gl` is below the renderers.

Warp announces its initialisation and every module load on stdout at its default log level
(`wp.config.quiet` of older versions is gone in 1.20), and its native library prints a
notice on stderr at every start on a machine without a CUDA driver, whatever the log level.
The command-line tools promise one-line output, so the engine lets through only Warp's
warnings and errors, and initialises Warp here with that one notice held back (anything else
it prints is passed on). Compiled modules go to Warp's default kernel cache.
"""

from __future__ import annotations

import os
import sys
import tempfile

import warp as wp

_NO_DRIVER = "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"


def _init_quietly() -> None:
    """`wp.init()` with the native library's stderr (file descriptor 2) read back, less the
    notice that this machine has no CUDA driver (the engine runs on the CPU device then)."""
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to keep clean (descriptor 2 closed)
        wp.init()
        return
    _flush()
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            wp.init()
        finally:
            _flush()
            os.dup2(saved, 2)
            os.close(saved)
        held.seek(0)
        lines = held.read().decode(errors="replace").splitlines(keepends=True)
    rest = "".join(line for line in lines if not line.startswith(_NO_DRIVER))
    if rest and sys.stderr is not None:
        sys.stderr.write(rest)


def _flush() -> None:
    if sys.stderr is not None:  # None when Python started without a stderr
        sys.stderr.flush()


wp.config.log_level = wp.LOG_WARNING
_init_quietly()

__all__ = ["wp"]
