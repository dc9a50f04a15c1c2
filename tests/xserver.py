"""A virtual X server (Xvfb) for the tests of windows: the live viewer and human rendering."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from collections.abc import Iterator

import pytest


def no_display_env() -> dict[str, str]:
    """This process's environment without any display."""
    return {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}


@contextlib.contextmanager
def virtual_display() -> Iterator[dict[str, str]]:
    """Start Xvfb; yields an environment whose DISPLAY is it. Without Xvfb the test skips,
    or fails under CI (`.ci/run` installs it, so there its absence is a broken set-up)."""
    exe = shutil.which("Xvfb")
    if exe is None:
        why = "Xvfb is not installed: apt-get install xvfb (.ci/run installs it)"
        pytest.fail(why) if os.environ.get("CI") else pytest.skip(why)
    read, write = os.pipe()
    server = subprocess.Popen(
        [exe, "-displayfd", str(write), "-screen", "0", "1280x1024x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    try:
        with os.fdopen(read) as pipe:
            number = pipe.readline().strip()  # written once the server accepts clients
        assert number.isdigit(), f"Xvfb did not start (exit status {server.poll()})"
        env = no_display_env()
        env["DISPLAY"] = f":{number}"
        yield env
    finally:
        server.terminate()
        server.wait(timeout=30)
