"""Sweeps as Ray tasks (`python -m museum_mj.sweep GRID --executor ray`).

The Ray executor must give the local executor's rows (same seeds, fingerprints and values),
resume what either executor left, refuse in one line when Ray is missing, cancel its tasks on
Ctrl-C and SIGTERM and stop as the local executor does (one line, 130 or 143), leave no Ray
process behind even when SIGKILLed, and run on the cluster of a `ray job submit` (with task
names saying what runs). Sweeps run as subprocesses in tmp_path, each starting (and
stopping) a private local Ray instance on this machine's cores; the job tests share one
local cluster (`ray start --head`, with its own token, ports and temp dir), stopped at the
end of the module. Every process a sweep or the cluster starts carries a marker in its
environment, so that a Ray process outliving its sweep can be found, and the cluster's
processes are stopped by that marker (not `ray stop`, which stops every Ray on the machine).
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
import uuid
from dataclasses import dataclass
from pathlib import Path

import pytest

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


def marked_processes(marker: str, folders: tuple[str, ...] = ()) -> list[int]:
    """Live (not zombie) processes whose environment carries `marker`, or with a file open
    under one of `folders` (a Ray session folder: a retitled Ray process may have lost the
    environment it started with)."""
    found = []
    needle = f"MUSEUM_MJ_TEST_MARKER={marker}".encode()
    prefixes = tuple(f.rstrip("/") + "/" for f in folders)
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            if stat[0] in ("Z", "X"):
                continue
            if needle in Path(f"/proc/{entry}/environ").read_bytes().split(b"\0") or (
                prefixes and any(t.startswith(prefixes) for t in open_files(entry))
            ):
                found.append(int(entry))
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            pass
    return found


def open_files(pid: str) -> list[str]:
    targets = []
    for fd in os.listdir(f"/proc/{pid}/fd"):
        with contextlib.suppress(OSError):
            targets.append(os.readlink(f"/proc/{pid}/fd/{fd}"))
    return targets


def sessions(pid: int) -> tuple[str, ...]:
    """The session folders of the local Ray instances the process `pid` started."""
    root = Path(os.environ.get("RAY_TMPDIR", "/tmp")) / "ray"
    return tuple(str(p) for p in root.glob(f"session_*_{pid}"))


def command_line(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def assert_no_process_left(
    marker: str, within: float = 20.0, folders: tuple[str, ...] = ()
) -> None:
    end = time.monotonic() + within
    while time.monotonic() < end and marked_processes(marker, folders):
        time.sleep(0.2)
    left = marked_processes(marker, folders)
    assert not left, f"Ray processes outlived the sweep: {[command_line(p) for p in left]}"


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
        "museum_mj.sweep: error: --executor ray: Ray is not installed; pip install '.[ray]' in "
        "a museum_mj checkout, or pip install 'ray[default]'"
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


def slow_grid(folder: Path) -> Path:
    """4 kinematic batches of 2 episodes, 1.8 s each (SlowWeight, 600 steps), interruptible."""
    variants = "".join(f"\n[variants.r{r[2:]}]\nsensing_range = {r}\n" for r in ("0.45", "0.5"))
    grid = write_grid(folder, "slow", modes=[SLOW], backends=["kinematic"], steps=600)
    grid.write_text(grid.read_text() + variants)
    return grid


def start_slow_sweep(tmp_path: Path, marker: str) -> tuple[subprocess.Popen[str], Path]:
    """A Ray sweep of `slow_grid`, one batch at a time, once its first batch is appended."""
    store = tmp_path / "o" / "results.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "museum_mj.sweep", str(slow_grid(tmp_path)), "--executor", "ray"]
        + ["--workers", "1", "--out", "o", "--no-report"],
        cwd=tmp_path,
        env=env(marker),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    end = time.monotonic() + TIMEOUT
    while not (store.exists() and store.read_bytes().count(b"\n") >= 2):
        if proc.poll() is not None or time.monotonic() > end:
            proc.kill()
            pytest.fail(f"the sweep did not start: {proc.communicate()}")
        time.sleep(0.02)
    return proc, store


def test_sigterm_stops_a_ray_sweep_in_one_line_with_143_as_locally(tmp_path):
    marker = uuid.uuid4().hex
    proc, store = start_slow_sweep(tmp_path, marker)
    try:
        proc.send_signal(signal.SIGTERM)  # inside ray.wait, Ray's compiled code
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, stderr
    assert "Traceback" not in stderr
    assert stderr.splitlines()[-1] == (
        "museum_mj.sweep: terminated; finished episodes are kept in o/results.jsonl, "
        "rerun to resume"
    )
    assert 2 <= len(rows(store)) < 8
    assert_no_process_left(marker, folders=sessions(proc.pid))


def test_after_a_sigkill_no_process_of_the_ray_sweep_is_left(tmp_path):
    marker = uuid.uuid4().hex
    proc, _ = start_slow_sweep(tmp_path, marker)
    # The agents (they come with ray[default]) by their titles or, still starting, scripts:
    wanted = [("gcs_server",), ("raylet",), ("dashboard.py",)]
    wanted += [("DashboardAgent", "dashboard/agent.py"), ("RuntimeEnvAgent", "agent/main.py")]
    end = time.monotonic() + 30
    while True:
        started = " ".join(command_line(p) for p in marked_processes(marker, sessions(proc.pid)))
        if all(any(n in started for n in names) for names in wanted):
            break
        assert time.monotonic() < end, f"not all of {wanted} started: {started}"
        time.sleep(0.1)
    proc.kill()
    proc.communicate()
    assert sessions(proc.pid)
    assert_no_process_left(marker, within=10.0, folders=sessions(proc.pid))


class FakeRay:
    """What RayExecutor._connect calls of `ray`, with an init that fails as told."""

    def __init__(self, init):
        self.init = init

    def shutdown(self) -> None:
        pass


def test_sigterm_while_ray_starts_reaches_the_sweeps_handler(monkeypatch):
    from museum_mj.lab.executors import RayExecutor

    class Stop(BaseException):
        pass

    def init(**options):  # as ray.init: its own SIGTERM handler, then the signal arrives
        signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(signum))
        signal.raise_signal(signal.SIGTERM)

    def on_sigterm(signum, frame):
        raise Stop()

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    executor = RayExecutor("127.0.0.1:6379")
    executor.ray = FakeRay(init)
    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        with pytest.raises(Stop):
            executor._connect()
        assert signal.getsignal(signal.SIGTERM) is on_sigterm  # the sweep's, not Ray's
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_ray_address_from_the_environment_unless_address_is_given(monkeypatch):
    from museum_mj.lab.cli import UsageError
    from museum_mj.lab.executors import RayExecutor

    seen: list[str] = []

    def init(address, **options):
        seen.append(address)
        raise ConnectionError("no cluster\nhere")

    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:6380")
    for given, source, used in [
        (None, "RAY_ADDRESS", "127.0.0.1:6380"),  # as inside `ray job submit`
        ("auto", "--address", "auto"),  # Ray itself then prefers RAY_ADDRESS
        ("127.0.0.1:1", "--address", "127.0.0.1:1"),
    ]:
        executor = RayExecutor(given)
        executor.ray = FakeRay(init)
        with pytest.raises(UsageError) as err:
            executor._connect()
        assert seen[-1] == used
        assert str(err.value) == (
            f"{source}: cannot connect to Ray at {used}: ConnectionError: no cluster here"
        )
        executor.close()


def test_ray_tasks_are_named_after_their_batch(tmp_path):
    from museum_mj.lab import grid as grids
    from museum_mj.lab.executors import task_name
    from museum_mj.lab.sweep import Task

    path = write_grid(tmp_path, "names")
    path.write_text(path.read_text() + "\n[variants.far]\nsensing_range = 0.6\n")
    g = grids.load_grid(path)
    far = [c for c in grids.configurations(g, 100, None) if c.variant == "far"][0]
    task = Task(far, "learning", "mujoco", (0, 1, 2, 5, 7, 8), g.name)
    assert task_name(task) == f"learning far/1t2r/{far.scenario.group} mujoco seeds 0-2,5,7-8"
    many = Task(far, "apf", "kinematic", tuple(range(0, 200, 2)), g.name)
    assert len(task_name(many)) < 120 and task_name(many).endswith("...")


# A local cluster, as `ray start --head` makes one, for the `ray job submit` tests.

RAY = Path(sys.executable).with_name("ray")  # the venv's Ray command line
if not RAY.exists():
    RAY = Path(shutil.which("ray") or "ray")


@dataclass
class Cluster:
    url: str  # the dashboard, where the Jobs API lives
    env: dict[str, str]  # of the `ray` commands: the cluster's token and marker

    def api(self, path: str) -> object:
        token = self.env["RAY_AUTH_TOKEN"]
        request = urllib.request.Request(
            self.url + path, headers={"Authorization": f"Bearer {token}"}
        )
        with urllib.request.urlopen(request, timeout=30) as response:
            return json.loads(response.read())

    def job(self, submission_id: str) -> dict:
        return self.api(f"/api/jobs/{submission_id}")  # type: ignore[return-value]

    def ray(self, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(RAY), *args],
            cwd=cwd,
            env=self.env,
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
        )


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster():
    marker = uuid.uuid4().hex
    # A short temp dir: Ray's socket paths in it must stay under 107 bytes.
    temp = Path(tempfile.mkdtemp(prefix="mjray", dir="/tmp"))
    e = env(marker)
    e["RAY_AUTH_TOKEN"] = secrets.token_hex(32)  # Ray 2.61 requires a token by default
    dashboard = free_port()
    start = [str(RAY), "start", "--head", "--node-ip-address=127.0.0.1", "--num-cpus=2"]
    start += [f"--port={free_port()}", "--include-dashboard=true", f"--dashboard-port={dashboard}"]
    start += [f"--ray-client-server-port={free_port()}", "--disable-usage-stats"]
    start += [f"--dashboard-agent-listen-port={free_port()}", f"--temp-dir={temp}"]
    try:
        res = subprocess.run(start, env=e, capture_output=True, text=True, timeout=TIMEOUT)
        assert res.returncode == 0, res.stdout + res.stderr
        yield Cluster(f"http://127.0.0.1:{dashboard}", e)
    finally:  # the cluster's processes, by their marker or their session folder
        end = time.monotonic() + 10
        while (left := marked_processes(marker, (str(temp),))) and time.monotonic() < end:
            for pid in left:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            time.sleep(0.2)
        shutil.rmtree(temp, ignore_errors=True)
        assert not left, f"cluster processes left: {[command_line(p) for p in left]}"


def test_a_sweep_submitted_as_a_ray_job_runs_on_that_cluster(cluster, tmp_path):
    from museum_mj.lab import sweep as sweeps

    work = tmp_path / "work"  # the job's working directory, uploaded by `ray job submit`
    work.mkdir()
    shutil.copy(REPO / "experiments" / "smoke.toml", work)
    args = ["--episodes", "2", "--steps", "20", "--backend", "kinematic", "--no-report"]
    res = cluster.ray(
        "job", "submit", "--address", cluster.url, "--submission-id", "rows",
        "--working-dir", str(work), "--", sys.executable, "-m", "museum_mj.sweep",
        "smoke.toml", "--executor", "ray", "--out", str(tmp_path / "job"), *args,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    assert cluster.job("rows")["status"] == "SUCCEEDED"
    local = tmp_path / "local"
    assert sweeps.main([str(work / "smoke.toml"), "--out", str(local), "--workers=1", *args]) == 0
    on_job = rows(tmp_path / "job" / "results.jsonl")
    assert len(on_job) == 12  # 2 groups x 3 modes x 2 episodes
    assert by_episode(on_job) == by_episode(rows(local / "results.jsonl"))
    # The tasks ran on this cluster (not on a private instance of the job's driver), named:
    job_id = cluster.job("rows")["job_id"]
    query = f"/api/v0/tasks?filter_keys=job_id&filter_predicates=%3D&filter_values={job_id}"
    tasks = cluster.api(query)["data"]["result"]["result"]  # type: ignore[index]
    assert sorted(t["name"] for t in tasks) == sorted(
        f"{mode} default/1t2r/{group} kinematic seeds 0-1"
        for mode in ("apf", "all-adjust", "learning")
        for group in ("homogeneous", "heterogeneous")
    )


def test_ray_job_stop_stops_the_sweep_in_one_line(cluster, tmp_path):
    work = tmp_path / "work"  # the policy comes with the working directory, on every worker
    work.mkdir()
    shutil.copy(slow_grid(tmp_path), work)
    shutil.copy(TESTS / "policies_for_tests.py", work)
    store = tmp_path / "job" / "results.jsonl"
    res = cluster.ray(
        "job", "submit", "--address", cluster.url, "--submission-id", "stop", "--no-wait",
        "--working-dir", str(work), "--", sys.executable, "-m", "museum_mj.sweep", "slow.toml",
        "--executor", "ray", "--workers", "1", "--out", str(store.parent), "--no-report",
    )  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    end = time.monotonic() + TIMEOUT
    while not (store.exists() and store.read_bytes().count(b"\n") >= 2):
        assert time.monotonic() < end and cluster.job("stop")["status"] in ("PENDING", "RUNNING")
        time.sleep(0.05)
    stop = cluster.ray("job", "stop", "--address", cluster.url, "stop")
    assert stop.returncode == 0, stop.stdout + stop.stderr
    assert cluster.job("stop")["status"] == "STOPPED"
    logs = cluster.api("/api/jobs/stop/logs")["logs"]  # type: ignore[index]
    assert "Traceback" not in logs
    assert logs.splitlines()[-1] == (
        f"museum_mj.sweep: terminated; finished episodes are kept in {store}, rerun to resume"
    )
    assert 2 <= len(rows(store)) < 8


def test_the_reaper_kills_what_carries_its_token_or_writes_in_its_folders(tmp_path):
    from museum_mj.lab import ray_reaper

    token = uuid.uuid4().hex
    folder = tmp_path / "session"
    folder.mkdir()
    (folder / "log").write_text("")
    hold = "import sys, time; f = open(*sys.argv[1:]); print(1, flush=True); time.sleep(60)"

    def child(mode: str, **extra: str) -> subprocess.Popen[str]:
        proc = subprocess.Popen(
            [sys.executable, "-c", hold, str(folder / "log"), mode],
            env={**os.environ, **extra}, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        proc.stdout.readline()  # type: ignore[union-attr]  # the file is open
        return proc

    carrier = child("r", **{ray_reaper.OWNER_VARIABLE: token})
    writer, reader = child("a"), child("r")  # a Ray log being written; a `tail -f` of it
    reaper = subprocess.Popen(
        [sys.executable, ray_reaper.__file__, token], stdin=subprocess.PIPE, text=True
    )
    try:
        assert ray_reaper.owned_processes(token, [str(folder)]) == {carrier.pid, writer.pid}
        reaper.communicate(f"{folder}\n", timeout=30)  # then EOF, as when the sweep dies
        assert carrier.wait(timeout=5) == -signal.SIGKILL
        assert writer.wait(timeout=5) == -signal.SIGKILL
        assert reader.poll() is None  # not Ray's: left alone
    finally:
        for proc in (carrier, writer, reader, reaper):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
