"""Every exit code of every command, decided once in `museum_mj.lab.cli.cli_main`.

0 done, 2 bad input before anything runs, 1 divergence or a failed write (the line names the
file and the reason), 130 Ctrl-C, 143 SIGTERM; always exactly one line on stderr and no
traceback. Most cases call the commands' `main(argv)` in this process (kinematic backend,
20-step episodes). A full disk is simulated per writer by an `os.fsync` that fails with
ENOSPC for one file name, as a full disk fails a flush (an OSError with no file name), and
shown for real on a 64 kB tmpfs (skipped where mounting one is not permitted). SIGTERM is
sent to a subprocess once its episode has begun, and in-process to every command. A sweep
refused with exit 2 leaves its folder as it was, a sweep whose folder is deleted or replaced
under it stops with exit 1 without recreating it, a dead worker process and a bug of
museum_mj are one line and exit 1 as well.
"""

from __future__ import annotations

import errno
import fcntl
import fnmatch
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from museum_mj import episode
from museum_mj.lab import bench, executors, fidelity, report
from museum_mj.lab import sweep as sweeps
from museum_mj.lab.executors import ExecutorFailed
from museum_mj.run import main as run_main
from museum_mj.sim.backends import SimulationDiverged
from museum_mj.viz.video import VideoWriter

REPO = Path(__file__).resolve().parents[1]
GRID = """name = "{name}"
scenarios = ["1t2r"]
groups = ["homogeneous"]
modes = ["apf"]
backends = ["kinematic"]
episodes = {episodes}
steps = 20
"""
# A user policy that says when its episode has begun, then takes its time (5 ms a step).
SLOW = """
import time
from pathlib import Path

import numpy as np


class Slow:
    def __init__(self, scenario, n_episodes, rngs):
        self.weights = np.ones((n_episodes, scenario.n_robots))

    def update(self, readings):
        Path("started").touch()
        time.sleep(0.005)
        return self.weights
"""


def one_line(capsys: pytest.CaptureFixture[str], rc: int, code: int, start: str) -> str:
    """The single stderr line of a command that returned `rc`, expected `code`."""
    err = capsys.readouterr().err
    assert rc == code, (rc, err)
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(start), lines[0]
    return lines[0]


def grid(folder: Path, name: str = "g", episodes: int = 2) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(GRID.format(name=name, episodes=episodes))
    return path


def sweep(folder: Path, *args: str) -> int:
    return sweeps.main([str(grid(folder)), "--out", str(folder / "out"), "--workers", "1", *args])


def full_disk(monkeypatch: pytest.MonkeyPatch, pattern: str) -> None:
    """Writes to files whose path matches `pattern` fail as on a full disk (ENOSPC)."""
    real = os.fsync

    def fsync(fd: int) -> None:
        if fnmatch.fnmatch(os.readlink(f"/proc/self/fd/{fd}"), pattern):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


def assert_no_part_files(folder: Path) -> None:
    assert not [p for p in folder.rglob("*") if ".part" in p.name]


# run


RUN = ["--mode", "apf", "--backend", "kinematic", "--steps", "20"]
NAME = "apf_1t2r_homogeneous_kinematic_seed0"


def test_run_done_is_0_and_bad_input_is_2(tmp_path, capsys):
    assert run_main([*RUN, "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().err == ""
    line = one_line(capsys, run_main([*RUN, "--seed", "-1"]), 2, "museum_mj.run: error: --seed")
    assert "non-negative" in line


@pytest.mark.parametrize(
    ("pattern", "file"),
    [
        ("*/results.jsonl", "results.jsonl"),
        (f"*/.{NAME}.*.part.json", f"{NAME}.json"),
        (f"*/.{NAME}.*.part.npz", f"{NAME}.npz"),
        (f"*/.{NAME}_weights.*.part.png", f"{NAME}_weights.png"),
    ],
    ids=["jsonl", "json", "npz", "png"],
)
def test_run_full_disk_is_1_naming_the_file(tmp_path, capsys, monkeypatch, pattern, file):
    full_disk(monkeypatch, pattern)
    line = one_line(capsys, run_main([*RUN, "--out", str(tmp_path)]), 1, "museum_mj.run: error")
    assert line.endswith(f"cannot write {tmp_path / file}: No space left on device"), line
    assert not (tmp_path / "results.jsonl").exists() or file == "results.jsonl"
    assert_no_part_files(tmp_path)


def test_an_output_that_is_a_pipe_or_device_is_refused_not_replaced(tmp_path, capsys):
    from museum_mj.atomic import write_atomic

    pipe = tmp_path / "pipe.mp4"
    os.mkfifo(pipe)
    rc = run_main([*RUN, "--out", str(tmp_path), "--video", str(pipe)])
    line = one_line(capsys, rc, 2, "museum_mj.run: error:")
    assert line.endswith(f"--video: {pipe} is not a regular file (a device or a pipe?)"), line
    with pytest.raises(FileExistsError, match="not a regular file"):
        write_atomic(pipe, "text")
    assert stat.S_ISFIFO(os.lstat(pipe).st_mode)
    assert os.listdir(tmp_path) == ["pipe.mp4"]


# sweep


def test_sweep_done_is_0_and_bad_input_is_2(tmp_path, capsys):
    assert sweep(tmp_path, "--no-report") == 0
    assert capsys.readouterr().err == ""
    one_line(capsys, sweep(tmp_path, "--episodes", "0"), 2, "museum_mj.sweep: error: --episodes")


@pytest.mark.parametrize(
    ("pattern", "file"),
    [
        ("*/out/results.jsonl", "results.jsonl"),
        ("*/out/.configs.*.part.json", "configs.json"),
        ("*/out/.REPORT.*.part.md", "REPORT.md"),
        ("*/out/.summary.*.part.json", "summary.json"),
        ("*/out/.waste_time.*.part.png", "waste_time.png"),
    ],
    ids=["rows", "manifest", "report", "summary", "figure"],
)
def test_sweep_full_disk_is_1_naming_the_file(tmp_path, capsys, monkeypatch, pattern, file):
    full_disk(monkeypatch, pattern)
    line = one_line(capsys, sweep(tmp_path), 1, "museum_mj.sweep: error: cannot write")
    assert line.endswith(f"{tmp_path / 'out' / file}: No space left on device"), line
    assert_no_part_files(tmp_path)


def test_an_executor_failure_is_1(tmp_path, capsys, monkeypatch):
    class Broken:
        def __init__(self, address):
            pass

        def __call__(self, tasks, on_rows, workers):
            raise ExecutorFailed("Ray: a worker died")

        def close(self):
            pass

    monkeypatch.setattr(executors, "RayExecutor", Broken)
    line = one_line(capsys, sweep(tmp_path, "--executor", "ray"), 1, "museum_mj.sweep: error")
    assert line.endswith("Ray: a worker died"), line


DEAD = """
import multiprocessing
import os

import numpy as np


class Dead:
    def __init__(self, scenario, n_episodes, rngs):
        self.weights = np.ones((n_episodes, scenario.n_robots))

    def update(self, readings):
        if multiprocessing.parent_process() is not None:  # in a worker: die without a word,
            os._exit(9)  # as the kernel's out-of-memory killer leaves it
"""


def test_a_dead_worker_is_1_in_one_line(tmp_path, capsys, monkeypatch):
    (tmp_path / "dead_policy.py").write_text(DEAD)
    monkeypatch.syspath_prepend(str(tmp_path))  # spawned workers take this sys.path
    rc = sweep(tmp_path, "--workers", "2", "--modes", "dead_policy:Dead")
    line = one_line(capsys, rc, 1, "museum_mj.sweep: error:")
    assert "a worker process died" in line and "rerun to resume" in line, line


def test_a_bug_is_one_line_and_1_unless_the_traceback_is_asked_for(tmp_path, capsys, monkeypatch):
    def bug(*args, **kwargs):
        raise KeyError("fingerprint")

    monkeypatch.setattr(report, "write_report", bug)
    sweep(tmp_path, "--no-report")
    capsys.readouterr()
    line = one_line(capsys, report.main([str(tmp_path / "out")]), 1, "museum_mj.report: internal")
    assert "KeyError: 'fingerprint'" in line and "MUSEUM_MJ_TRACEBACK=1" in line, line
    monkeypatch.setenv("MUSEUM_MJ_TRACEBACK", "1")
    with pytest.raises(KeyError):
        report.main([str(tmp_path / "out")])


@pytest.mark.parametrize("case", ["other-grid", "bad-manifest", "bad-row", "locked"])
def test_a_refused_sweep_leaves_the_folder_as_it_was(tmp_path, capsys, case):
    assert sweep(tmp_path, "--no-report") == 0
    folder = tmp_path / "folder"
    folder.mkdir()
    if case == "other-grid":  # rows of grid g, without their lock and manifest
        shutil.copy(tmp_path / "out" / "results.jsonl", folder)
    elif case == "bad-manifest":
        (folder / "configs.json").write_text("[1, 2]\n")
    elif case == "bad-row":
        (folder / "results.jsonl").write_text('{"mode": 1}\n')
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with open(folder / ".lock", "a+") as held:
        if case == "locked":
            fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        else:
            os.unlink(folder / ".lock")
        rc = sweeps.main([str(grid(tmp_path, "h")), "--out", str(folder), "--workers", "1"])
    one_line(capsys, rc, 2, "museum_mj.sweep: error:")
    after = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert after == before | ({".lock": b""} if case == "locked" else {})


def test_a_sweep_refused_after_taking_the_lock_removes_the_folder_it_made(tmp_path, capsys):
    def refused(tasks, on_rows, workers):
        raise sweeps.ConfigError("mode: refused by the test")

    out = tmp_path / "new"
    with pytest.MonkeyPatch.context() as m:
        m.setattr(sweeps, "execute", refused)
        rc = sweeps.main([str(grid(tmp_path)), "--out", str(out), "--workers", "1"])
    one_line(capsys, rc, 2, "museum_mj.sweep: error: mode")
    assert not out.exists()


@pytest.mark.parametrize("replace", [False, True], ids=["deleted", "replaced"])
def test_a_sweep_whose_folder_vanishes_stops_with_1(tmp_path, capsys, monkeypatch, replace):
    out = tmp_path / "out"

    def vanishing(tasks, on_rows, workers):
        on_rows(sweeps.run_task(tasks[0]))
        shutil.rmtree(out)
        if replace:
            out.mkdir()
        for task in tasks[1:]:
            on_rows(sweeps.run_task(task))

    monkeypatch.setattr(sweeps, "execute", vanishing)
    two_batches = ["--modes", "apf", "all-adjust", "--episodes", "1"]
    rc = sweeps.main([str(grid(tmp_path)), "--out", str(out), "--workers", "1", *two_batches])
    line = one_line(capsys, rc, 1, "museum_mj.sweep: error: --out")
    assert "deleted or replaced during the sweep" in line, line
    if replace:
        assert os.listdir(out) == []  # the new folder got no rows
    else:
        assert not out.exists()


# report


def test_report_codes(tmp_path, capsys, monkeypatch):
    assert sweep(tmp_path, "--no-report") == 0
    out = tmp_path / "out"
    assert report.main([str(out)]) == 0
    assert capsys.readouterr().err == ""
    one_line(capsys, report.main([str(tmp_path / "none")]), 2, "museum_mj.report: error:")
    for name in ("REPORT.md", "summary.csv", "waste_time.png"):
        stem, suffix = name.split(".")
        with monkeypatch.context() as m:
            full_disk(m, f"*/out/.{stem}.*.part.{suffix}")
            line = one_line(capsys, report.main([str(out)]), 1, "museum_mj.report: error:")
        assert line.endswith(f"cannot write {out / name}: No space left on device"), line
    assert_no_part_files(out)


# fidelity and bench


def test_fidelity_codes(tmp_path, capsys, monkeypatch):
    args = ["--episodes", "1", "--steps", "20", "--out", str(tmp_path)]
    one_line(capsys, fidelity.main(["--episodes", "0"]), 2, "museum_mj.fidelity: error: --ep")
    for pattern, name in (
        ("*/.drift.*.part.png", "drift.png"),
        ("*/.fidelity.*.part.json", "fidelity.json"),
        ("*/.FIDELITY.*.part.md", "FIDELITY.md"),
    ):
        with monkeypatch.context() as m:
            full_disk(m, pattern)
            line = one_line(capsys, fidelity.main(args), 1, "museum_mj.fidelity: error:")
        assert line.endswith(f"cannot write {tmp_path / name}: No space left on device"), line
    assert_no_part_files(tmp_path)


def test_bench_bad_output_is_2_and_a_full_disk_1(tmp_path, capsys, monkeypatch):
    rc = bench.main(["--quick", "--out", str(tmp_path)])
    one_line(capsys, rc, 2, "museum_mj.bench: error: --out")
    measured = {"measured": "nothing"}
    monkeypatch.setattr(bench, "run_bench", lambda quick, cold_compile=False: measured)
    full_disk(monkeypatch, "*/.bench.*.part.json")
    line = one_line(capsys, bench.main(["--out", str(tmp_path / "bench.json")]), 1, "museum_mj")
    assert line.endswith(f"cannot write {tmp_path / 'bench.json'}: No space left on device")
    assert not list(tmp_path.iterdir())


# every command: divergence 1, Ctrl-C 130, SIGTERM 143 (sent to this process, whose handler
# cli_main installs while the command runs)


def _diverge() -> None:
    raise SimulationDiverged("episode 0 (seed 0): non-finite state at step 3")


def _ctrl_c() -> None:
    raise KeyboardInterrupt


def _sigterm() -> None:
    assert callable(signal.getsignal(signal.SIGTERM)), "no SIGTERM handler: it would kill pytest"
    os.kill(os.getpid(), signal.SIGTERM)
    while True:  # the handler raises here
        time.sleep(0.01)


STOPS = {
    "diverged": (_diverge, 1, "simulation diverged: episode 0"),
    "ctrl-c": (_ctrl_c, 130, "interrupted"),
    "sigterm": (_sigterm, 143, "terminated"),
}
# Where each command runs its work, and its arguments (tmp_path as OUT).
COMMANDS = {
    "run": (episode, "run_episode", run_main, [*RUN, "--out", "{out}"]),
    "sweep": (sweeps, "execute", sweeps.main, ["{grid}", "--out", "{out}", "--workers", "1"]),
    "report": (report, "write_report", report.main, ["{out}"]),
    "fidelity": (fidelity, "steady_state", fidelity.main, ["--steps", "20", "--out", "{out}"]),
    "bench": (bench, "run_bench", bench.main, ["--quick"]),
}


@pytest.mark.parametrize("stop", STOPS)
@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_stops_with_its_code(tmp_path, capsys, monkeypatch, command, stop):
    where, name, main, args = COMMANDS[command]
    how, code, message = STOPS[stop]
    monkeypatch.setattr(where, name, lambda *args, **kwargs: how())
    argv = [a.format(out=tmp_path, grid=grid(tmp_path)) for a in args]
    before = signal.getsignal(signal.SIGTERM)
    line = one_line(capsys, main(argv), code, f"museum_mj.{command}: {message}")
    if command == "sweep" and code != 1:
        assert "finished episodes are kept" in line and "rerun to resume" in line, line
    assert signal.getsignal(signal.SIGTERM) is before  # restored


# a real full disk


@pytest.fixture
def tiny_disk(tmp_path: Path):
    """A 64 kB tmpfs at tmp_path/disk (needs root)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)], capture_output=True
    )
    if mount.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs (needs root): {mount.stderr.decode().strip()}")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=True)


def fill(disk: Path) -> None:
    """Take every free byte of `disk`."""
    try:
        with open(disk / "filler", "wb") as f:
            while True:
                f.write(b"\0" * 1024)
                f.flush()
    except OSError as err:
        assert err.errno == errno.ENOSPC, err


def test_a_full_disk_is_one_line_and_1_for_sweep_and_report(tmp_path, tiny_disk, capsys):
    assert sweep(tmp_path, "--no-report") == 0
    (tiny_disk / "out").mkdir()
    for name in ("results.jsonl", "configs.json"):
        shutil.copy(tmp_path / "out" / name, tiny_disk / "out")
    fill(tiny_disk)
    line = one_line(capsys, report.main([str(tiny_disk / "out")]), 1, "museum_mj.report: error:")
    assert line.endswith("No space left on device") and str(tiny_disk / "out") in line, line
    rc = sweeps.main([str(grid(tmp_path)), "--out", str(tiny_disk / "new"), "--workers", "1"])
    line = one_line(capsys, rc, 1, "museum_mj.sweep: error: cannot write")
    assert line.endswith("No space left on device") and str(tiny_disk / "new") in line, line


def test_run_video_on_a_full_disk_is_one_line(tiny_disk):
    out = tiny_disk / "out"
    res = subprocess.run(
        [sys.executable, "-m", "museum_mj.run", *RUN, "--steps", "40", "--video-every", "1"]
        + ["--out", str(out), "--video"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 1, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0].startswith(f"museum_mj.run: error: cannot write {out / NAME}.mp4: "), lines
    assert "the encoder (ffmpeg) failed" in lines[0] and "No space left" in lines[0], lines
    assert_no_part_files(tiny_disk)


def test_the_video_writer_stopped_mid_stream_by_a_full_disk_says_why(tiny_disk, capfd):
    noise = np.random.default_rng(0).integers(0, 256, (2000, 64, 64, 3), dtype=np.uint8)
    with pytest.raises(OSError) as caught, VideoWriter(tiny_disk / "v.mp4") as writer:
        for frame in noise:  # incompressible: the disk is full long before the last frame
            writer.append(frame)
    assert writer.frames < len(noise)
    message = str(caught.value)
    assert message.startswith("the encoder (ffmpeg) failed: ") and "No space left" in message
    assert "\n" not in message
    assert capfd.readouterr().err == ""  # ffmpeg printed nothing of its own
    assert os.listdir(tiny_disk) == []


# SIGTERM


@pytest.mark.parametrize(
    ("module", "args"),
    [
        ("run", ["--backend", "kinematic", "--steps", "5000"]),
        ("fidelity", ["--episodes", "1", "--steps", "5000"]),
    ],
)
def test_sigterm_is_143_with_one_line(tmp_path, module, args):
    (tmp_path / "slow_policy.py").write_text(SLOW)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(tmp_path)])}
    proc = subprocess.Popen(
        [sys.executable, "-m", f"museum_mj.{module}", "--mode", "slow_policy:Slow", *args]
        + ["--out", "out"],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    end = time.monotonic() + 60
    while not (tmp_path / "started").exists():
        assert proc.poll() is None and time.monotonic() < end, proc.communicate()
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.splitlines() == [f"museum_mj.{module}: terminated"], err
    assert not [p for p in (tmp_path / "out").rglob("*") if p.is_file()]
