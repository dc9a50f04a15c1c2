"""The reaper of a local Ray instance: `python museum_mj/lab/ray_reaper.py TOKEN`.

`museum_mj.lab.executors.RayExecutor` starts it before it starts a local Ray instance, whose
processes all inherit `OWNER_VARIABLE=TOKEN` in their environment, and then writes the
instance's session folder to the reaper's stdin (one line). When the sweep closes the stdin,
or dies (even by SIGKILL, which closes it too), the reaper kills every live process that
carries the token or writes a file in the session folder (Ray's processes write their logs
there; a retitled process may have lost its environment). Ray's kernel fate-sharing already
stops the gcs, raylet and dashboard with the sweep; without the reaper the dashboard agent
and the runtime-env agent stay behind (for a minute or more: they try to report the
raylet's death to the dead gcs). Linux only (it reads /proc); standard library only, so that
it starts in milliseconds.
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
    """Read session folders from stdin (one a line) until it closes (the sweep ended or
    died), then kill, for at most REAP_S, every process of `owned_processes`."""
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # outlive the sweep, briefly
        signal.signal(s, signal.SIG_IGN)
    spare = {os.getpid(), os.getppid()}  # the sweep itself, while it closes, is not killed
    folders = [line.decode(errors="replace").strip() for line in sys.stdin.buffer]
    end = time.monotonic() + REAP_S
    while time.monotonic() < end:
        pids = owned_processes(token, [f for f in folders if f]) - spare
        if not pids:
            return
        for pid in pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.1)


def owned_processes(token: str, folders: list[str]) -> set[int]:
    """Live processes (not zombies) whose environment carries `OWNER_VARIABLE=token`, or that
    hold a file in one of `folders` open for writing."""
    needle = f"{OWNER_VARIABLE}={token}".encode()
    prefixes = tuple(f.rstrip("/") + "/" for f in folders)
    found = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                if f.read().rsplit(b")", 1)[1].split()[0] in (b"Z", b"X"):
                    continue
            with open(f"/proc/{entry}/environ", "rb") as f:
                mine = needle in f.read().split(b"\0")
            if mine or (prefixes and _writes_under(entry, prefixes)):
                found.add(int(entry))
        except (OSError, IndexError):  # gone, or not ours to read
            pass
    return found


def _writes_under(pid: str, prefixes: tuple[str, ...]) -> bool:
    for fd in os.listdir(f"/proc/{pid}/fd"):
        with contextlib.suppress(OSError, ValueError, StopIteration):
            if not os.readlink(f"/proc/{pid}/fd/{fd}").startswith(prefixes):
                continue
            with open(f"/proc/{pid}/fdinfo/{fd}") as info:
                flags = next(int(line.split()[1], 8) for line in info if line.startswith("flags"))
            if flags & (os.O_WRONLY | os.O_RDWR):  # a log being written, not a `tail -f`
                return True
    return False


if __name__ == "__main__":
    reap(sys.argv[1])
