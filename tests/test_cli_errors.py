"""Bad input to run, fidelity and bench: exit code 2 and one line on stderr, before anything runs.

Every command runs as a real subprocess in a scratch folder. The weight policy of the runs is
`spy_policy:Spy` (written into that folder), which leaves a file `simulated` as soon as an
episode takes a step: its absence shows that the input was refused before any simulation.
A failure to write the outputs (the file-size limit RLIMIT_FSIZE stands for a full disk) is
exit code 1, with one line too; either way no file is left under its final name and no
temporary file is left at all.
"""

from __future__ import annotations

import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from handmade import SPY

OUTPUT_SUFFIXES = {".json", ".jsonl", ".npz", ".png", ".mp4", ".md"}


@pytest.fixture
def scratch(tmp_path: Path) -> Path:
    """A folder with the spy policy, a file, a folder, a clash and an oversized config."""
    (tmp_path / "spy_policy.py").write_text(SPY)
    (tmp_path / "afile").write_text("")
    (tmp_path / "adir").mkdir()
    (tmp_path / "clash" / "results.jsonl").mkdir(parents=True)  # a folder in a file's way
    (tmp_path / "huge.toml").write_text("steps = 100000000000\n")
    return tmp_path


def command(
    module: str, *args: str, cwd: Path, fsize: int | None = None
) -> subprocess.CompletedProcess[str]:
    """`python -m museum_mj.<module> args` in `cwd`; `fsize`: largest file it may write, B."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run(
        [sys.executable, "-m", f"museum_mj.{module}", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=None if fsize is None else limit,
    )


def assert_one_line(res: subprocess.CompletedProcess[str], module: str, code: int) -> str:
    """The failure's single stderr line, after checking the exit code and the output."""
    assert res.returncode == code, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].strip(), res.stderr
    assert lines[0].startswith(f"museum_mj.{module}: error: "), lines[0]
    assert res.stdout == ""
    return lines[0]


def assert_nothing_written(folder: Path) -> None:
    assert not (folder / "simulated").exists(), "the input was refused only after simulating"
    left = [p for p in folder.rglob("*") if p.is_file()]
    assert not [p for p in left if ".part" in p.name], left
    assert not [p for p in left if p.suffix in OUTPUT_SUFFIXES], left


RUN_CASES = {
    "steps_too_many": (["--steps", "1000000000000"], "--steps: at most 10000000 control steps"),
    "steps_too_many_in_config": (["--config", "huge.toml"], "at most 10000000"),
    "width_odd": (["--width", "641", "--video"], "641x480: H.264 (yuv420p) needs even sides"),
    "width_beyond_buffer": (["--width", "100000", "--video"], "offscreen buffer 1920x1080"),
    "height_odd": (["--height", "481", "--video"], "needs even sides"),
    "height_beyond_buffer": (["--height", "1082", "--video"], "offscreen buffer 1920x1080"),
    "height_odd_side_by_side": (
        ["--height", "481", "--video", "--side-by-side"],
        "1280x481",
    ),
    "camera_unknown": (["--camera", "nosuch", "--video"], "unknown camera 'nosuch'"),
    "video_fps_too_high": (["--video-fps", "5000"], "--video-fps: at most 1000"),
    "video_too_many_frames": (
        ["--video", "--video-every", "1", "--steps", "200000"],
        "more than 100000",
    ),
    "video_is_a_folder": (["--video", "adir"], "--video: adir is a directory"),
    "video_under_a_file": (["--video", "afile/clip.mp4"], "--video: afile is a file"),
    "out_is_a_file": (["--out", "afile"], "--out: afile is a file, not a directory"),
    "out_under_a_file": (["--out", "afile/sub"], "Not a directory"),
    "out_not_creatable": (["--out", "/proc/museum_mj_test"], "--out: cannot write in /proc"),
    "out_output_name_taken": (["--out", "clash"], "results.jsonl is a directory"),
    "mode_unknown": (["--mode", "nosuch"], "unknown mode 'nosuch'"),
    "mode_module_missing": (["--mode", "nosuch.module:X"], "cannot import 'nosuch.module'"),
    "mode_class_missing": (["--mode", "spy_policy:Nope"], "has no class 'Nope'"),
    "mode_class_unbuildable": (["--mode", "collections:OrderedDict"], "cannot be built"),
}


@pytest.mark.parametrize("case", RUN_CASES)
def test_run_refuses_bad_input_before_simulating(scratch, case):
    args, message = RUN_CASES[case]
    mode = [] if "--mode" in args else ["--mode", "spy_policy:Spy"]
    res = command("run", *args, *mode, "--backend", "kinematic", cwd=scratch)
    assert message in assert_one_line(res, "run", 2)
    assert_nothing_written(scratch)


FIDELITY_CASES = {
    "scenario_unknown": (["--scenario", "5t5r"], "invalid choice: '5t5r'"),
    "mode_unknown": (["--mode", "greedy"], "unknown mode 'greedy'"),
    "episodes_not_a_number": (["--episodes", "x"], "--episodes: invalid int value"),
    "steps_zero": (["--steps", "0"], "--steps: must be a positive integer"),
    "too_many_episode_steps": (["--episodes", "1000", "--steps", "20000"], "at most 500000"),
    "out_is_a_file": (["--out", "afile"], "--out: afile is a file"),
    "out_under_a_file": (["--out", "afile/sub"], "Not a directory"),
    "unknown_flag": (["--no-such-flag"], "unrecognized arguments"),
}


@pytest.mark.parametrize("case", FIDELITY_CASES)
def test_fidelity_refuses_bad_input_before_simulating(scratch, case):
    args, message = FIDELITY_CASES[case]
    mode = [] if "--mode" in args else ["--mode", "spy_policy:Spy"]
    res = command("fidelity", *args, *mode, cwd=scratch)
    assert message in assert_one_line(res, "fidelity", 2)
    assert_nothing_written(scratch)


BENCH_CASES = {
    "unknown_flag": (["--nope"], "unrecognized arguments: --nope"),
    "out_is_a_folder": (["--out", "adir"], "--out: adir is a directory"),
    "out_under_a_file": (["--out", "afile/bench.json"], "--out: afile is a file"),
    "out_not_creatable": (["--out", "/proc/museum_mj_test/bench.json"], "cannot write in"),
}


@pytest.mark.parametrize("case", BENCH_CASES)
def test_bench_refuses_bad_input_before_measuring(scratch, case):
    args, message = BENCH_CASES[case]
    start = time.monotonic()
    res = command("bench", "--quick", *args, cwd=scratch)
    assert message in assert_one_line(res, "bench", 2)
    assert time.monotonic() - start < 60, "the quick bench ran before the refusal"
    assert_nothing_written(scratch)


@pytest.mark.parametrize("module", ["run", "fidelity", "bench"])
def test_help(tmp_path, module):
    res = command(module, "--help", cwd=tmp_path)
    assert res.returncode == 0 and res.stderr == ""
    assert res.stdout.startswith(f"usage: python -m museum_mj.{module}")
    assert "Exit status" in res.stdout


def test_the_spy_does_see_a_simulation(scratch):
    res = command(
        "run", "--mode", "spy_policy:Spy", "--backend", "kinematic", "--steps", "5", cwd=scratch
    )
    assert res.returncode == 0, res.stderr
    assert (scratch / "simulated").exists()


# A full disk: the largest file a command may write is 64 bytes (RLIMIT_FSIZE; Python ignores
# SIGXFSZ, so a longer write fails with EFBIG, and the killed ffmpeg is noticed).
DISK_FULL_CASES = {
    "run": (
        "run",
        ["--mode", "apf", "--backend", "kinematic", "--steps", "50", "--out", "o"],
        "cannot write o/apf_1t2r_homogeneous_kinematic_seed0.npz: File too large",
    ),
    "run_video": (
        "run",
        ["--mode", "apf", "--backend", "kinematic", "--steps", "30", "--out", "o", "--video"],
        "cannot write o/apf_1t2r_homogeneous_kinematic_seed0.mp4",
    ),
    "fidelity": (
        "fidelity",
        ["--mode", "apf", "--episodes", "1", "--steps", "10", "--out", "o"],
        "cannot write o/drift.png: File too large",
    ),
}


@pytest.mark.parametrize("case", DISK_FULL_CASES)
def test_a_failed_write_is_exit_1_and_leaves_no_file(tmp_path, case):
    module, args, message = DISK_FULL_CASES[case]
    res = command(module, *args, cwd=tmp_path, fsize=64)
    assert message in assert_one_line(res, module, 1)
    assert_nothing_written(tmp_path)


def test_bench_failed_write_is_exit_1_and_leaves_no_file(tmp_path):
    code = (
        "import sys\n"
        "from museum_mj.lab import bench\n"
        "bench.run_bench = lambda quick, cold_compile=False: {'figures': list(range(100))}\n"
        "sys.exit(bench.main(['--json', '--out', 'r/bench.json']))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (64, 64)),
    )
    assert "cannot write r/bench.json: File too large" in assert_one_line(res, "bench", 1)
    assert_nothing_written(tmp_path)


def test_ctrl_c_is_one_line_and_exit_130(scratch):
    # Ctrl-C as a terminal sends it: to a process whose SIGINT is at its default. A process
    # that inherits SIGINT ignored (started in the background by a non-interactive shell, as
    # a CI job may be) keeps ignoring it, as every Unix program and Python itself do; one CI
    # run's pytest worker had it so, and the run then went on for the test's whole minute.
    proc = subprocess.Popen(
        [sys.executable, "-m", "museum_mj.run", "--mode", "spy_policy:Spy"]
        + ["--backend", "kinematic", "--steps", "10000000", "--out", "o"],
        cwd=scratch,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 120
        while not (scratch / "simulated").exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.poll()
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert stderr.splitlines() == ["museum_mj.run: interrupted"] and stdout == ""
    (scratch / "simulated").unlink()
    assert_nothing_written(scratch)
