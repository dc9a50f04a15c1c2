"""The reaper of a local Ray instance: `python museum_mj/lab/ray_reaper.py TOKEN`.

`museum_mj.lab.executors.RayExecutor` starts it before it starts a local Ray instance, whose
processes all inherit `OWNER_VARIABLE=TOKEN` in their environment. When the sweep closes the
reaper's stdin, or dies (even by SIGKILL, which closes it too), the reaper kills every live
process carrying the token. Ray's kernel fate-sharing already stops the gcs, raylet and
dashboard with the sweep; without the reaper the dashboard agent and the runtime-env agent
stay behind (for a minute or more: they try to report the raylet's death to the dead gcs).
Linux only (it reads /proc); standard library only, so that it starts in milliseconds.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time

OWNER_VARIABLE = "MUSEUM_MJ_RAY_OWNER"  # in the environment of a local instance's processes
REAP_S = 10.0  # s, at most, that the reaper keeps killing what carries the token


def reap(token: str) -> None:
    """Wait until stdin closes (the sweep ended or died), then kill, for at most REAP_S,
    every process whose environment carries `OWNER_VARIABLE=token`."""
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # outlive the sweep, briefly
        signal.signal(s, signal.SIG_IGN)
    while sys.stdin.buffer.read(4096):
        pass
    end = time.monotonic() + REAP_S
    while time.monotonic() < end:
        pids = owned_processes(token) - {os.getpid()}
        if not pids:
            return
        for pid in pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.1)


def owned_processes(token: str) -> set[int]:
    """Live processes (not zombies) whose environment carries `OWNER_VARIABLE=token`."""
    needle = f"{OWNER_VARIABLE}={token}".encode()
    found = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                if f.read().rsplit(b")", 1)[1].split()[0] in (b"Z", b"X"):
                    continue
            with open(f"/proc/{entry}/environ", "rb") as f:
                if needle in f.read().split(b"\0"):
                    found.add(int(entry))
        except (OSError, IndexError):  # gone, or not ours to read
            pass
    return found


if __name__ == "__main__":
    reap(sys.argv[1])
