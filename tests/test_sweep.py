"""Sweeps a researcher can trust: resume after kills, torn lines, refused mixes, the folder
lock, no orphaned workers, clean interrupts, one-line errors, user policies, exact resume.

Every sweep here is tiny (kinematic backend, 100-300 steps, 1-3 episodes, at most 2
workers) and runs as `python -m museum_mj.sweep` in a subprocess, in tmp_path. Sweeps that
must be interrupted on cue use `policies_for_tests:SlowWeight` (APF with a 3 ms sleep per
control step): slow without using the CPU, deterministic per seed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
TESTS = REPO / "tests"
SLOW = "policies_for_tests:SlowWeight"
HALF = "policies_for_tests:HalfWeight"
TIMEOUT = 60  # s, for any one command


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(REPO), str(TESTS)])
    e.pop("MUJOCO_GL", None)
    return e


def write_grid(folder: Path, name: str, variants: dict[str, str] | None = None, **keys) -> Path:
    """A grid file `folder/<name>.toml`; `keys` are the grid's top-level keys, `variants`
    maps a variant name to its TOML body."""
    table = {
        "name": name,
        "scenarios": ["1t2r"],
        "groups": ["homogeneous"],
        "modes": ["apf"],
        "backends": ["kinematic"],
        "episodes": 2,
        "steps": 100,
        **keys,
    }
    lines = [f"{k} = {json.dumps(v)}" for k, v in table.items()]
    for vname, body in (variants or {}).items():
        lines += ["", f"[variants.{vname}]", body]
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def kill_grid(folder: Path) -> Path:
    """8 slow rows in 4 batches of 2: two variants x two scenarios, 2 episodes of 200 steps."""
    return write_grid(
        folder,
        "kills",
        scenarios=["1t2r", "3t3r"],
        modes=[SLOW],
        steps=200,
        variants={"a": "", "b": "sensing_range = 0.6"},
    )


def sweep(cwd: Path, *args: str, timeout: float = TIMEOUT) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "museum_mj.sweep", *map(str, args)],
        cwd=cwd,
        env=env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def start_sweep(cwd: Path, *args: str) -> subprocess.Popen:
    """A sweep in the background, with Ctrl-C delivered as Python's KeyboardInterrupt even if
    the test runner itself ignores SIGINT (a background job of a shell)."""
    return subprocess.Popen(
        [sys.executable, "-m", "museum_mj.sweep", *map(str, args)],
        cwd=cwd,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def episodes_run(result: subprocess.CompletedProcess) -> int:
    """N from the sweep's 'N episodes run' line."""
    lines = [line for line in result.stdout.splitlines() if "episodes run" in line]
    assert len(lines) == 1, result.stdout
    return int(lines[0].split(": ", 1)[1].split()[0])


def rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def canonical(rows_: list[dict]) -> list[str]:
    """Rows as canonical JSON, sorted: equal lists are equal multisets of rows."""
    return sorted(json.dumps(r, sort_keys=True) for r in rows_)


def key(row: dict) -> tuple:
    return (row["fingerprint"], row["mode"], row["backend"], row["seed"], row["steps"])


def complete_lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.exists() else 0


def wait_for_lines(path: Path, n: int, proc: subprocess.Popen, timeout: float = 30) -> int:
    """Poll until `path` holds at least n complete lines; returns how many it holds."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        have = complete_lines(path)
        if have >= n:
            return have
        assert proc.poll() is None, f"sweep ended early: {proc.communicate()}"
        time.sleep(0.01)
    raise AssertionError(f"{path} did not reach {n} lines in {timeout} s")


def proc_stat(pid: int) -> tuple[str, int] | None:
    """(state, ppid) of a live process, None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    fields = text.rsplit(")", 1)[1].split()
    return fields[0], int(fields[1])


def children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            stat = proc_stat(int(entry))
            if stat is not None and stat[1] == pid:
                out.append(int(entry))
    return out


def running(pid: int) -> bool:
    """Alive and not a zombie (a zombie has exited; only its parent has not reaped it)."""
    stat = proc_stat(pid)
    return stat is not None and stat[0] not in ("Z", "X")


def wait_for_workers(proc: subprocess.Popen, n: int = 2, timeout: float = 30) -> list[int]:
    """The sweep's children once `n` pool workers are among them and busy."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, f"sweep ended early: {proc.communicate()}"
        kids = children(proc.pid)
        workers = []
        for k in kids:
            try:
                if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes():
                    workers.append(k)
            except FileNotFoundError:
                pass
        if len(workers) >= n:
            time.sleep(0.2)  # let them import and start their first batch
            return sorted(set(kids) | set(children(proc.pid)))
        time.sleep(0.02)
    raise AssertionError(f"no {n} workers within {timeout} s")


def assert_gone(pids: list[int], within: float = 5.0) -> None:
    end = time.monotonic() + within
    while time.monotonic() < end and any(running(p) for p in pids):
        time.sleep(0.05)
    left = [p for p in pids if running(p)]
    assert not left, f"processes outlived the sweep: {left}"


def one_error_line(result: subprocess.CompletedProcess | tuple, code: int = 2) -> str:
    """The single stderr line of a failed command (exit `code`, no traceback)."""
    rc, err = (result.returncode, result.stderr) if hasattr(result, "returncode") else result
    assert rc == code, (rc, err)
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    return lines[0]


# 1. Kills at several points, resumed, give the uninterrupted rows.


def test_sigkill_at_several_points_then_resume_gives_the_uninterrupted_rows(tmp_path):
    grid = kill_grid(tmp_path)
    reference = sweep(tmp_path, grid, "--out", "ref", "--workers", "2", "--no-report")
    assert reference.returncode == 0, reference.stderr
    expected = rows(tmp_path / "ref" / "results.jsonl")
    assert len(expected) == 8 and len({key(r) for r in expected}) == 8

    store = tmp_path / "killed" / "results.jsonl"
    seen = []
    for at in (1, 3):
        proc = start_sweep(tmp_path, grid, "--out", "killed", "--workers", "2", "--no-report")
        wait_for_lines(store, at, proc)
        proc.kill()
        proc.wait(timeout=TIMEOUT)
        seen.append(complete_lines(store))
    assert all(n < 8 for n in seen), f"a kill came too late to interrupt anything: {seen}"
    final = sweep(tmp_path, grid, "--out", "killed", "--workers", "2", "--no-report")
    assert final.returncode == 0, final.stderr
    assert canonical(rows(store)) == canonical(expected)
    again = sweep(tmp_path, grid, "--out", "killed", "--workers", "2", "--no-report")
    assert episodes_run(again) == 0


# 2. A torn last line is cut off, said once, and its episode rerun.


def test_torn_last_line_is_cut_into_side_file_and_said_in_one_line(tmp_path):
    grid = write_grid(tmp_path, "torn", groups=["homogeneous", "heterogeneous"])
    assert sweep(tmp_path, grid, "--out", "out", "--workers", "1", "--no-report").returncode == 0
    store = tmp_path / "out" / "results.jsonl"
    whole = store.read_bytes()
    lines = whole.splitlines(keepends=True)
    torn = lines[-1][: len(lines[-1]) // 2]
    store.write_bytes(b"".join(lines[:-1]) + torn)

    result = sweep(tmp_path, grid, "--out", "out", "--workers", "1", "--no-report")
    assert result.returncode == 0, result.stderr
    said = [line for line in result.stdout.splitlines() if "torn" in line]
    assert len(said) == 1, result.stdout
    assert episodes_run(result) == 1
    side = tmp_path / "out" / "results.jsonl.torn"
    assert side.read_bytes() == torn + b"\n"
    assert store.read_bytes().endswith(b"\n")
    final = rows(store)  # every line parses: nothing was glued onto the torn one
    assert canonical(final) == canonical([json.loads(line) for line in lines])
    assert len({key(r) for r in final}) == len(final) == 4

    quiet = sweep(tmp_path, grid, "--out", "out", "--workers", "1", "--no-report")
    assert "torn" not in quiet.stdout and episodes_run(quiet) == 0


# 3. A different configuration into the same folder is refused, results untouched.


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished 2-episode sweep of grid `same` (1t2r homogeneous apf, 100 steps)."""
    base = tmp_path_factory.mktemp("finished")
    grid = write_grid(base, "same")
    result = sweep(base, grid, "--out", "out", "--workers", "1", "--no-report")
    assert result.returncode == 0, result.stderr
    return base


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--config", "range.toml"], "sensing_range"),
        (["--steps", "300"], "steps: 100 -> 300"),
        (["--config", "apf.toml"], "apf.robot_repulsion_range"),
    ],
)
def test_changed_configuration_is_refused_naming_the_difference(finished, extra, named):
    (finished / "range.toml").write_text("sensing_range = 0.6\n")
    (finished / "apf.toml").write_text("[apf]\nrobot_repulsion_range = 0.45\n")
    store = finished / "out" / "results.jsonl"
    before = store.read_bytes()
    result = sweep(finished, finished / "same.toml", "--out", "out", *extra, "--no-report")
    line = one_error_line(result)
    assert named in line, line
    assert store.read_bytes() == before


def test_folder_of_another_grid_is_refused(finished):
    store = finished / "out" / "results.jsonl"
    before = store.read_bytes()
    other = write_grid(finished, "other")  # the same museum, another name
    line = one_error_line(sweep(finished, other, "--out", "out", "--no-report"))
    assert "'same'" in line and "'other'" in line, line
    assert store.read_bytes() == before


def test_refused_sweep_leaves_a_torn_tail_alone(finished, tmp_path):
    """A refusal changes nothing in the folder, not even the torn-line repair."""
    import shutil

    folder = tmp_path / "out"
    shutil.copytree(finished / "out", folder)
    store = folder / "results.jsonl"
    store.write_bytes(store.read_bytes() + b'{"mode": "apf", "backe')
    before = store.read_bytes()
    (tmp_path / "range.toml").write_text("sensing_range = 0.6\n")
    grid = write_grid(tmp_path, "same")
    result = sweep(tmp_path, grid, "--out", "out", "--config", "range.toml", "--no-report")
    one_error_line(result)
    assert store.read_bytes() == before
    assert not (folder / "results.jsonl.torn").exists()


@pytest.mark.parametrize(
    "setting", ['preset = "3t3r"', 'group = "heterogeneous"', "steps = 300", "n_robots = 3"]
)
@pytest.mark.parametrize("where", ["config", "variant"])
def test_grid_owned_keys_are_refused_in_overrides(tmp_path, setting, where):
    if where == "config":
        grid = write_grid(tmp_path, "owned")
        (tmp_path / "over.toml").write_text(setting + "\n")
        result = sweep(tmp_path, grid, "--out", "out", "--config", "over.toml")
    else:
        grid = write_grid(tmp_path, "owned", variants={"v": setting})
        result = sweep(tmp_path, grid, "--out", "out")
    line = one_error_line(result)
    assert repr(setting.split(" = ")[0]) in line, line
    assert not (tmp_path / "out" / "results.jsonl").exists()


def test_two_variants_of_one_configuration_are_refused(tmp_path):
    """Variants that resolve to the same museum would write the same (fingerprint, mode,
    backend, seed, steps) twice and the report would pool them as twice the episodes."""
    grid = write_grid(tmp_path, "twins", variants={"a": "", "c": "sensing_range = 0.5"})
    line = one_error_line(sweep(tmp_path, grid, "--out", "out", "--workers", "1"))
    assert "'a'" in line and "'c'" in line, line
    assert not (tmp_path / "out" / "results.jsonl").exists()


# 4. Two sweeps into one folder: the second is refused while the first holds the lock.


def test_second_concurrent_sweep_is_refused_and_nothing_is_doubled(tmp_path):
    grid = kill_grid(tmp_path)
    lock = tmp_path / "out" / ".lock"
    first = start_sweep(tmp_path, grid, "--out", "out", "--workers", "2", "--no-report")
    end = time.monotonic() + 30
    while not (lock.exists() and lock.read_text().startswith("pid")):
        assert time.monotonic() < end and first.poll() is None, first.communicate()
        time.sleep(0.01)
    second = sweep(tmp_path, grid, "--out", "out", "--workers", "1", "--no-report")
    line = one_error_line(second)
    assert "in use" in line and f"pid {first.pid}" in line, line
    out, err = first.communicate(timeout=TIMEOUT)
    assert first.returncode == 0, err
    assert episodes_run(subprocess.CompletedProcess([], 0, out, err)) == 8
    third = sweep(tmp_path, grid, "--out", "out", "--workers", "1", "--no-report")
    assert episodes_run(third) == 0
    final = rows(tmp_path / "out" / "results.jsonl")
    assert len(final) == len({key(r) for r in final}) == 8


def test_simultaneous_sweeps_never_double_a_row(tmp_path):
    grid = kill_grid(tmp_path)
    procs = [
        start_sweep(tmp_path, grid, "--out", "out", "--workers", "1", "--no-report")
        for _ in range(2)
    ]
    results = [(p, *p.communicate(timeout=TIMEOUT)) for p in procs]
    codes = sorted(p.returncode for p, _, _ in results)
    assert codes in ([0, 0], [0, 2]), [(p.returncode, e) for p, _, e in results]
    for p, _, err in results:
        if p.returncode == 2:
            assert "in use" in one_error_line((2, err))
    final = rows(tmp_path / "out" / "results.jsonl")
    assert len(final) == len({key(r) for r in final}) == 8


# 5-6. No worker outlives the sweep: SIGKILL, Ctrl-C, SIGTERM.


def test_sigkill_of_the_sweep_leaves_no_worker(tmp_path):
    grid = kill_grid(tmp_path)
    proc = start_sweep(tmp_path, grid, "--out", "out", "--workers", "2", "--no-report")
    kids = wait_for_workers(proc)
    assert all(running(k) for k in kids)
    proc.kill()
    proc.wait(timeout=TIMEOUT)
    assert_gone(kids)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_prints_one_line_exits_and_leaves_no_worker(tmp_path, sig, code):
    grid = kill_grid(tmp_path)
    proc = start_sweep(tmp_path, grid, "--out", "out", "--workers", "2", "--no-report")
    kids = wait_for_workers(proc)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=TIMEOUT)
    line = one_error_line((proc.returncode, err), code)
    assert "rerun to resume" in line, line
    assert "episodes run" not in out
    assert_gone(kids)
    store = tmp_path / "out" / "results.jsonl"
    kept = rows(store) if store.exists() else []  # whatever was kept is whole
    assert len(kept) < 8 and len({key(r) for r in kept}) == len(kept)


# 7. Bad inputs: exit 2, one line, no traceback.


@pytest.mark.parametrize(
    "args",
    [
        ["--out", "afile"],
        ["--episodes", "0"],
        ["--episodes", "-1"],
        ["--episodes", "true"],
        ["--episodes", "2.5"],
        ["--steps", "0"],
        ["--steps", "lots"],
        ["--seeds", "5:2"],
        ["--seeds", "3:3"],
        ["--seeds", "-1:2"],
        ["--seeds", "x"],
        ["--workers", "0"],
        ["--backend", "webots"],
        ["--modes", "nope"],
        ["--modes", "apf", "no_such_module:Policy"],
        ["--modes", "policies_for_tests:NoSuchClass"],
        ["--config", "missing.toml"],
        ["--config", "broken.toml"],
        ["--config", "unknown_key.toml"],
        ["--bogus"],
    ],
    ids=lambda a: " ".join(a),
)
def test_bad_arguments_exit_2_with_one_line(tmp_path, args):
    grid = write_grid(tmp_path, "bad")
    (tmp_path / "afile").write_text("a file, not a folder\n")
    (tmp_path / "broken.toml").write_text("sensing_range = = 0.6\n")
    (tmp_path / "unknown_key.toml").write_text("sensing_rnage = 0.6\n")
    one_error_line(sweep(tmp_path, grid, *args, "--no-report"))
    assert (tmp_path / "afile").read_text() == "a file, not a folder\n"
    assert not (tmp_path / "experiments").exists()


@pytest.mark.parametrize(
    "grid_text",
    [
        None,  # missing file
        'name = "g"\nscenarios = ["1t2r"]\ncolour = "red"\n',  # unknown key
        'name = "g"\nscenarios = ["1t2r"]\nmodes = ["apf", "nope"]\n',  # unknown mode
        'name = "g"\nscenarios = ["9t9r"]\n',
        'name = "g"\nscenarios = ["1t2r"]\nepisodes = 0\n',
        'name = "g"\nscenarios = ["1t2r"]\nsteps = true\n',
        'name = "g"\n',
        "name = \n",
        b"\xff\xfe name",
    ],
    ids=[
        "missing",
        "unknown-key",
        "unknown-mode",
        "unknown-scenario",
        "episodes-0",
        "steps-bool",
        "no-scenarios",
        "bad-toml",
        "not-utf8",
    ],
)
def test_bad_grid_files_exit_2_with_one_line(tmp_path, grid_text):
    path = tmp_path / "g.toml"
    if isinstance(grid_text, bytes):
        path.write_bytes(grid_text)
    elif grid_text is not None:
        path.write_text(grid_text)
    one_error_line(sweep(tmp_path, path, "--out", "out", "--backend", "kinematic"))
    assert not (tmp_path / "out" / "results.jsonl").exists()


@pytest.mark.parametrize(
    "content",
    [b"42\n", b"{}\n", b"[1, 2]\n", b"null\n", b"\xff\xfe\xfa\n", b'{"mode": "apf"}\n'],
    ids=["42", "empty-object", "list", "null", "not-utf8", "partial-row"],
)
def test_results_file_that_is_not_rows_is_refused_untouched(tmp_path, content):
    grid = write_grid(tmp_path, "junk")
    (tmp_path / "out").mkdir()
    store = tmp_path / "out" / "results.jsonl"
    store.write_bytes(content)
    one_error_line(sweep(tmp_path, grid, "--out", "out", "--workers", "1"))
    assert store.read_bytes() == content
    assert not (tmp_path / "out" / "results.jsonl.torn").exists()


def test_report_that_cannot_be_written_exits_2_naming_the_output(finished, tmp_path):
    """Root writes through chmod: a folder standing where summary.json goes blocks it."""
    import shutil

    shutil.copytree(finished / "out", tmp_path / "out")
    (tmp_path / "out" / "summary.json" / "inside").mkdir(parents=True)
    result = sweep(tmp_path, write_grid(tmp_path, "same"), "--out", "out", "--workers", "1")
    assert episodes_run(result) == 0
    line = one_error_line(result)
    assert "summary.json" in line and ".part" not in line, line
    assert not [p for p in (tmp_path / "out").rglob("*") if ".part" in p.name]


def test_help_exits_0_with_usage():
    result = subprocess.run(
        [sys.executable, "-m", "museum_mj.sweep", "--help"],
        env=env(),
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage:") and "--seeds" in result.stdout
    assert result.stderr == ""


# 8. A researcher's own policy runs through run and sweep.


def test_user_policy_runs_through_run(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "museum_mj.run",
            "--mode",
            HALF,
            "--backend",
            "kinematic",
            "--steps",
            "200",
            "--out",
            "out",
            "--json",
        ],
        cwd=tmp_path,
        env=env(),
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout.splitlines()[-1])
    assert summary["mode"] == HALF and summary["steps"] == 200
    assert summary["half_weight"] == {"weight": 0.5, "updates": 200}
    (trace,) = (tmp_path / "out").glob("*.npz")
    assert ":" not in trace.name
    weights = np.load(trace)["weight_trace"]
    assert weights.shape == (200, 2) and np.all(weights == 0.5)


def test_user_policy_runs_through_sweep(tmp_path):
    grid = write_grid(tmp_path, "user", groups=["homogeneous", "heterogeneous"], steps=200)
    result = sweep(tmp_path, grid, "--out", "out", "--workers", "2", "--modes", "apf", HALF)
    assert result.returncode == 0, result.stderr
    assert episodes_run(result) == 8
    found = rows(tmp_path / "out" / "results.jsonl")
    assert Counter(r["mode"] for r in found) == {"apf": 4, HALF: 4}
    for r in found:
        if r["mode"] == HALF:
            assert r["half_weight"] == {"weight": 0.5, "updates": 200}
        else:
            assert "half_weight" not in r
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert {c["mode"] for c in summary["configurations"]} == {"apf", HALF}


# 10. Resume skips exactly what is present.


def test_resume_runs_exactly_the_missing_seeds(tmp_path):
    grid = write_grid(tmp_path, "resume", groups=["homogeneous", "heterogeneous"])
    store = tmp_path / "out" / "results.jsonl"
    args = ("--out", "out", "--workers", "1", "--no-report")

    first = sweep(tmp_path, grid, *args)
    assert episodes_run(first) == 4
    before = store.read_bytes()

    second = sweep(tmp_path, grid, *args)
    assert episodes_run(second) == 0
    assert store.read_bytes() == before

    third = sweep(tmp_path, grid, *args, "--episodes", "3")
    assert episodes_run(third) == 2
    new = [json.loads(line) for line in store.read_bytes()[len(before) :].splitlines()]
    assert sorted((r["group"], r["seed"]) for r in new) == [
        ("heterogeneous", 2),
        ("homogeneous", 2),
    ]
    middle = store.read_bytes()

    fourth = sweep(tmp_path, grid, *args, "--seeds", "2:4")
    assert episodes_run(fourth) == 2
    new = [json.loads(line) for line in store.read_bytes()[len(middle) :].splitlines()]
    assert sorted((r["group"], r["seed"]) for r in new) == [
        ("heterogeneous", 3),
        ("homogeneous", 3),
    ]
    final = rows(store)
    assert len(final) == len({key(r) for r in final}) == 8

    fresh = sweep(tmp_path, grid, "--out", "fresh", "--workers", "1", "--seeds", "2:4")
    assert episodes_run(fresh) == 4
    fresh_rows = rows(tmp_path / "fresh" / "results.jsonl")
    assert sorted(r["seed"] for r in fresh_rows) == [2, 2, 3, 3]
    # the same seed gives the same row whichever sweep ran it
    assert canonical(fresh_rows) == canonical([r for r in final if r["seed"] >= 2])
