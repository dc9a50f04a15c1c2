"""Sweeps as Ray tasks (`python -m museum_mj.sweep GRID --executor ray`).

The Ray executor must give the local executor's rows (same seeds, fingerprints and values),
resume what either executor left, refuse in one line when Ray is missing, and cancel its
tasks on Ctrl-C. Sweeps run as subprocesses in tmp_path, each starting (and stopping) a
private local Ray instance on this machine's cores. Every process a sweep starts carries a
marker in its environment, so that a Ray process outliving its sweep can be found.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TESTS = REPO / "tests"
SLOW = "policies_for_tests:SlowWeight"
TIMEOUT = 180  # s, for one sweep (a Ray instance starts in about 5-10 s on 2 cores)


def env(marker: str = "") -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(REPO), str(TESTS)])
    e["MUSEUM_MJ_TEST_MARKER"] = marker
    e.pop("MUJOCO_GL", None)
    e.pop("RAY_ADDRESS", None)  # a private local instance, never a cluster found by chance
    return e


def write_grid(folder: Path, name: str, **keys: object) -> Path:
    table = {
        "name": name,
        "scenarios": ["1t2r"],
        "groups": ["homogeneous", "heterogeneous"],  # two configurations
        "modes": ["learning"],
        "backends": ["kinematic", "mujoco"],
        "episodes": 2,
        "steps": 200,
        **keys,
    }
    path = folder / f"{name}.toml"
    path.write_text("".join(f"{k} = {json.dumps(v)}\n" for k, v in table.items()))
    return path


def sweep(cwd: Path, *args: object, marker: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "museum_mj.sweep", *map(str, args), "--no-report"],
        cwd=cwd,
        env=env(marker),
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )


def rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def by_episode(rows_: list[dict]) -> list[dict]:
    return sorted(rows_, key=lambda r: (r["fingerprint"], r["mode"], r["backend"], r["seed"]))


def episodes_run(result: subprocess.CompletedProcess[str]) -> int:
    lines = [line for line in result.stdout.splitlines() if "episodes run" in line]
    assert len(lines) == 1, (result.stdout, result.stderr)
    return int(lines[0].split(": ", 1)[1].split()[0])


def marked_processes(marker: str) -> list[int]:
    """Live (not zombie) processes whose environment carries `marker`."""
    found = []
    needle = f"MUSEUM_MJ_TEST_MARKER={marker}".encode()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            if stat[0] in ("Z", "X"):
                continue
            if needle in Path(f"/proc/{entry}/environ").read_bytes().split(b"\0"):
                found.append(int(entry))
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            pass
    return found


def assert_no_process_left(marker: str, within: float = 20.0) -> None:
    end = time.monotonic() + within
    while time.monotonic() < end and marked_processes(marker):
        time.sleep(0.2)
    assert not marked_processes(marker), "Ray processes outlived the sweep"


def test_without_ray_the_ray_executor_is_one_line_and_exit_2(tmp_path):
    grid = write_grid(tmp_path, "noray")
    code = (
        "import sys\n"
        "sys.modules['ray'] = None  # import ray raises ImportError, as when not installed\n"
        "from museum_mj.lab import sweep\n"
        f"sys.exit(sweep.main([{str(grid)!r}, '--executor', 'ray', '--out', 'o']))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env(), capture_output=True, text=True
    )
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert res.stderr.splitlines() == [
        "museum_mj.sweep: error: --executor ray: Ray is not installed; pip install 'museum_mj[ray]'"
    ]
    assert not (tmp_path / "o").exists()  # refused before the folder was touched


def test_address_needs_the_ray_executor(tmp_path):
    res = sweep(tmp_path, write_grid(tmp_path, "addr"), "--address", "auto", "--out", "o")
    assert res.returncode == 2
    assert res.stderr.splitlines() == ["museum_mj.sweep: error: --address: needs --executor ray"]


def test_mujoco_rows_do_not_depend_on_the_thread_count(tmp_path):
    from museum_mj.lab import grid as grids
    from museum_mj.lab.sweep import Task, run_task

    g = grids.load_grid(write_grid(tmp_path, "threads"))
    config = grids.configurations(g, 100, None)[0]
    task = Task(config, "learning", "mujoco", (3, 4, 5), g.name)
    assert run_task(task, nthread=1) == run_task(task) == run_task(task, nthread=3)


BAD_REPORT = """
import numpy as np


class BadReport:
    \"\"\"Weight 1.0; its report() claims the reserved row key 'seed': a ConfigError.\"\"\"

    def __init__(self, scenario, n_episodes, rngs):
        self.weights = np.ones((n_episodes, scenario.n_robots))

    def update(self, readings):
        return self.weights

    def report(self):
        return [{"seed": 1} for _ in range(self.weights.shape[0])]
"""


def test_a_failing_task_stops_the_sweep_as_the_local_executor_does(tmp_path):
    (tmp_path / "bad_policy.py").write_text(BAD_REPORT)  # found through the sweep's folder
    grid = write_grid(tmp_path, "bad", modes=["bad_policy:BadReport"])
    marker = uuid.uuid4().hex
    on_ray = sweep(tmp_path, grid, "--executor", "ray", "--out", "ray", marker=marker)
    local = sweep(tmp_path, grid, "--out", "local")
    message = "museum_mj.sweep: error: mode: bad_policy:BadReport.report() uses reserved keys"
    for res in (on_ray, local):
        assert res.returncode == 2, res.stderr
        assert "Traceback" not in res.stderr
        assert [line for line in res.stderr.splitlines() if line.startswith("museum_mj")] == [
            f"{message} ['seed']"
        ]
    assert_no_process_left(marker)


def test_ray_rows_equal_the_local_rows_and_resume(tmp_path):
    grid = write_grid(tmp_path, "tiny")
    marker = uuid.uuid4().hex
    start = time.monotonic()
    on_ray = sweep(tmp_path, grid, "--executor", "ray", "--out", "ray", marker=marker)
    ray_s = time.monotonic() - start
    assert on_ray.returncode == 0, on_ray.stderr
    assert episodes_run(on_ray) == 8  # 2 configurations x 2 backends x 2 episodes
    local = sweep(tmp_path, grid, "--out", "local")
    assert local.returncode == 0, local.stderr
    ray_rows, local_rows = (
        rows(tmp_path / "ray/results.jsonl"),
        rows(tmp_path / "local/results.jsonl"),
    )
    assert len(ray_rows) == len(local_rows) == 8
    assert by_episode(ray_rows) == by_episode(local_rows)
    assert json.loads((tmp_path / "ray/configs.json").read_text()) == json.loads(
        (tmp_path / "local/configs.json").read_text()
    )
    assert_no_process_left(marker)
    again = sweep(tmp_path, grid, "--executor", "ray", "--out", "ray")
    assert again.returncode == 0 and episodes_run(again) == 0  # resume: nothing left to run
    print(f"ray sweep {ray_s:.1f} s")


def test_ctrl_c_cancels_the_ray_tasks_and_the_local_executor_resumes(tmp_path):
    # 8 slow batches (3 ms a step, 300 steps), one at a time: interrupted after the first.
    ranges = ("0.45", "0.5", "0.55", "0.6")
    variants = "".join(f"\n[variants.r{r[2:]}]\nsensing_range = {r}\n" for r in ranges)
    grid = write_grid(tmp_path, "slow", modes=[SLOW], backends=["kinematic"], steps=300)
    grid.write_text(grid.read_text() + variants)
    marker = uuid.uuid4().hex
    store = tmp_path / "o" / "results.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "museum_mj.sweep", str(grid), "--executor", "ray"]
        + ["--workers", "1", "--out", "o", "--no-report"],
        cwd=tmp_path,
        env=env(marker),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        end = time.monotonic() + TIMEOUT
        while not (store.exists() and store.read_bytes().count(b"\n") >= 2):
            assert proc.poll() is None and time.monotonic() < end, proc.communicate()
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert stderr.splitlines()[-1].startswith("museum_mj.sweep: interrupted; finished episodes")
    kept = rows(store)
    assert 2 <= len(kept) < 16
    assert_no_process_left(marker)
    resumed = sweep(tmp_path, grid, "--out", "o")
    assert resumed.returncode == 0, resumed.stderr
    assert episodes_run(resumed) == 16 - len(kept)
    assert len({(r["fingerprint"], r["seed"]) for r in rows(store)}) == 16
