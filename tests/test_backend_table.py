"""Backends as a table: the lab asks capabilities, never names, so a third backend is one class
and one registration.

The toy third backend below is the twin's dynamics declared physical; it is registered in ONE
place (the `toy` fixture) and then runs through the sweep (rows stored), the report (its own
rows in the physics section, paired with the twin), `run --side-by-side` and fidelity, with no
other module changed. A scan of the package's source shows no module outside the backends
compares a backend with a literal name.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from museum_mj.lab import fidelity, physics
from museum_mj.lab import grid as grids
from museum_mj.lab.report import write_report
from museum_mj.lab.store import read_rows
from museum_mj.lab.sweep import run_sweep
from museum_mj.lab.tasks import run_task
from museum_mj.sim import backend_table
from museum_mj.sim.backend_table import Capabilities
from museum_mj.sim.backends import make_batch
from museum_mj.sim.backends.kinematic import KinematicBackend
from museum_mj.sim.scenario import ConfigError, Scenario

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "museum_mj"


class ToyPhysics(KinematicBackend):
    """A toy third backend: the twin's unicycle, declared physical, one thread per batch."""

    name = "toy"
    capabilities = Capabilities(physical=True, threads="process")


@pytest.fixture
def toy() -> Iterator[str]:
    """The toy backend, registered for one test: the only place it is named to the package."""
    backend_table.register("toy", ToyPhysics)
    try:
        yield "toy"
    finally:
        backend_table.unregister("toy")


def test_each_class_declares_the_capabilities_it_is_registered_with():
    for name in backend_table.names():
        cls = backend_table.load(name)
        assert cls.name == name and cls.capabilities == backend_table.capabilities(name)
    assert backend_table.twin() == "kinematic"
    assert backend_table.physical() == ("mujoco",)
    assert backend_table.paired() == ("kinematic", "mujoco")
    assert backend_table.capabilities("mujoco").threads == "pool"
    assert backend_table.capabilities("kinematic").threads == "process"


def test_a_registration_that_disagrees_with_its_class_is_refused_when_loaded():
    backend_table.register(
        "toy", "test_backend_table:ToyPhysics", Capabilities(physical=True, threads="pool")
    )
    try:
        with pytest.raises(TypeError, match="registered as 'toy'"):
            make_batch(Scenario.preset("1t2r"), "toy", [0])
    finally:
        backend_table.unregister("toy")
    with pytest.raises(ValueError, match="already the twin"):
        backend_table.register(
            "twin2", "x:Y", Capabilities(physical=False, twin=True, threads="process")
        )
    with pytest.raises(ValueError, match="already registered"):
        backend_table.register("mujoco", ToyPhysics)
    with pytest.raises(ConfigError, match="unknown backend 'nope'"):
        backend_table.capabilities("nope")


def test_chassis_velocity_is_asked_of_any_backend(toy):
    sc = Scenario.preset("1t2r")
    for name in backend_table.names():
        sim = make_batch(sc, name, [0, 1])
        if backend_table.capabilities(name).chassis_velocity:
            assert sim.chassis_velocity().shape == (2, sc.n_robots, 3)
        else:
            with pytest.raises(NotImplementedError, match=f"backend {name!r} has no chassis"):
                sim.chassis_velocity()


TABLE_ONLY = """
import sys
sys.modules["mujoco"] = None
sys.modules["dm_control"] = None
from museum_mj.sim import backend_table
print(backend_table.twin(), *backend_table.physical())
print(sorted(m for m in sys.modules if m.startswith("museum_mj.sim.backends")))
"""


def test_the_table_reads_without_mujoco_or_any_backend_module():
    result = subprocess.run(
        [sys.executable, "-c", TABLE_ONLY],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == ["kinematic mujoco", "[]"]


GRID = """
name = "three"
scenarios = ["1t2r"]
groups = ["homogeneous"]
modes = ["apf"]
backends = ["kinematic", "mujoco", "toy"]
episodes = 3
steps = 60
"""


@pytest.fixture
def swept(toy: str, tmp_path: Path) -> Path:
    """A sweep of the twin, mujoco and the toy (the toy in 2 worker processes)."""
    (tmp_path / "three.toml").write_text(GRID)
    grid = grids.load_grid(tmp_path / "three.toml")  # the grid file accepts the toy's name
    out = tmp_path / "out"
    assert run_sweep(grid, out, workers=2, say=lambda _: None) == 9
    return out


def test_sweep_runs_the_third_backend_and_stores_its_rows(swept):
    rows, _ = read_rows(swept / "results.jsonl")
    by_backend = {
        b: sorted(r["seed"] for r in rows if r["backend"] == b)
        for b in ("toy", "kinematic", "mujoco")
    }
    assert by_backend == {"toy": [0, 1, 2], "kinematic": [0, 1, 2], "mujoco": [0, 1, 2]}
    toy_rows = {r["seed"]: r for r in rows if r["backend"] == "toy"}
    twin_rows = {r["seed"]: r for r in rows if r["backend"] == "kinematic"}
    for seed, row in toy_rows.items():  # the twin's dynamics: the twin's metrics
        assert row["fingerprint"] == twin_rows[seed]["fingerprint"]
        assert row["waste_time_s"] == pytest.approx(twin_rows[seed]["waste_time_s"], abs=1e-9)


def test_report_pairs_every_physical_backend_with_the_twin(swept):
    text = write_report(swept).read_text()
    section = text[text.index("## Physics against the twin") :]
    for backend in ("mujoco", "toy"):
        assert f"### {backend} against the twin" in section
        assert f"Paired on seeds: {backend} minus kinematic" in section
        assert f": {backend} - kinematic |" in section
    rows, _ = read_rows(swept / "results.jsonl")
    assert physics.paired_backends(rows) == ["mujoco", "toy"]
    table = physics.paired_backend_table(rows, backend="toy")
    assert len(table) == 3 and "| 1t2r | homogeneous | apf | 3 |" in table[2]
    assert " *" not in table[2]  # the same dynamics: no difference excludes 0


def test_one_physical_backend_keeps_the_section_as_it_was():
    rows = [
        {"backend": b, "scenario": "1t2r", "group": "homogeneous", "mode": "apf", "seed": s,
         "waste_time_s": float(s), "mean_targets_observed": 0.5, "mean_free_robots": 1.0,
         "mean_unneeded_robots": 0.0, "control_dt": 0.032, "steps": 10}
        for b in ("kinematic", "mujoco") for s in range(3)
    ]  # fmt: skip
    lines = physics.section(rows)
    assert lines[0] == "## Physics against the twin (closed loop, variant default)"
    assert not any(line.startswith("###") for line in lines)
    assert lines[2].startswith("Paired on seeds: mujoco minus kinematic, mean [95 % CI]")


def test_run_side_by_side_accepts_the_third_backend(toy, tmp_path):
    from museum_mj import run

    assert run.side_by_side_backends("toy") == ["toy", "kinematic"]
    assert run.side_by_side_backends("mujoco") == ["mujoco", "kinematic"]
    assert run.side_by_side_backends("kinematic") == ["mujoco", "toy", "kinematic"]
    args = ["--mode", "apf", "--backend", "toy", "--steps", "20", "--out", str(tmp_path)]
    video = ["--video", "--side-by-side", "--video-every", "10", "--width", "96", "--height", "64"]
    assert run.main([*args, *video, "--json"]) == 0
    summary = json.loads((tmp_path / "apf_1t2r_homogeneous_toy_seed0.json").read_text())
    assert summary["backend"] == "toy"
    assert sorted(summary["side_by_side"]) == ["kinematic", "toy"]
    assert (tmp_path / "apf_1t2r_homogeneous_toy_seed0.mp4").stat().st_size > 0


def test_fidelity_measures_the_third_backend_and_skips_what_it_lacks(toy, tmp_path):
    args = ["--backend", "toy", "--mode", "apf", "--episodes", "2", "--steps", "20"]
    assert fidelity.main([*args, "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "fidelity.json").read_text())
    assert report["backend"] == "toy" and report["steady_state"] == []
    drift = report["closed_loop"]["one_step_position_error_mm"]
    assert drift["p99"] == pytest.approx(0.0, abs=1e-9)  # the twin predicts itself exactly
    text = (tmp_path / "FIDELITY.md").read_text()
    assert text.startswith("# Physics fidelity: toy against the kinematic twin (1t2r)")
    assert "not measured: toy has no chassis velocities" in text
    with pytest.raises(fidelity.UsageError, match="no chassis velocities"):
        fidelity.steady_state(Scenario.preset("1t2r"), backend="toy")


# Files that still compare a backend with a literal name, outside this part's reach; each is
# dropped from here once its comparison is a capability question (the scan then holds it).
NOT_YET: dict[str, str] = {}  # files allowed to compare a backend's name, and why


def _compares_a_name(source: str, names: set[str]) -> list[str]:
    """Each comparison (==, !=, in, <=, ...) in `source` with a literal backend name, or a
    literal tuple, list or set of them, on one side: "line: comparison"."""

    def literal(node: ast.AST) -> bool:
        if isinstance(node, ast.Constant):
            return node.value in names
        if isinstance(node, ast.Tuple | ast.List | ast.Set):
            return any(literal(e) for e in node.elts)
        return False

    return [
        f"{node.lineno}: {ast.unparse(node)}"
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.Compare) and any(map(literal, [node.left, *node.comparators]))
    ]


def test_the_scan_finds_every_form_of_name_comparison():
    source = (
        'a = task.backend == "mujoco"\n'
        'b = "kinematic" != t.backend\n'
        'c = {"mujoco", "kinematic"} <= set(seen)\n'
        'd = name in ("mujoco",)\n'
        "e = backend_table.capabilities(name).physical\n"
    )
    found = _compares_a_name(source, set(backend_table.names()))
    assert [line.split(":")[0] for line in found] == ["1", "2", "3", "4"]


def test_no_module_compares_a_backend_with_a_literal_name():
    names = set(backend_table.names())
    sources = [
        p
        for p in sorted(PACKAGE.rglob("*.py"))
        if "backends" not in p.relative_to(PACKAGE).parts and p.name != "backend_table.py"
    ]
    assert PACKAGE / "lab" / "sweep.py" in sources and PACKAGE / "run.py" in sources
    found = {str(p.relative_to(REPO)): _compares_a_name(p.read_text(), names) for p in sources}
    assert {p: f for p, f in found.items() if f and p not in NOT_YET} == {}
    for path in NOT_YET:  # an exemption no longer needed is dropped, so the scan holds it
        assert found[path], f"{path}: no longer compares a name; drop it from NOT_YET"


def test_ray_tasks_know_the_third_backend(toy, tmp_path, monkeypatch):
    """Each Ray task carries the sweep's table, so a worker builds the toy's batches."""
    from museum_mj.lab.executors import RayExecutor

    here = str(Path(__file__).parent)  # where the workers import this module (the toy) from
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([here, str(REPO)]))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    (tmp_path / "toy.toml").write_text(GRID.replace('"kinematic", "mujoco", "toy"', '"toy"'))
    grid = grids.load_grid(tmp_path / "toy.toml")
    executor = RayExecutor()
    try:
        assert run_sweep(grid, tmp_path / "out", executor=executor, say=lambda _: None) == 3
    finally:
        executor.close()
    rows, _ = read_rows(tmp_path / "out" / "results.jsonl")
    assert sorted((r["backend"], r["seed"]) for r in rows) == [("toy", 0), ("toy", 1), ("toy", 2)]


class SmallBatches(ToyPhysics):
    """The toy, taking at most 2 episodes a batch."""

    name = "small"
    capabilities = Capabilities(physical=True, threads="process", max_batch=2)


def test_sweep_plans_batches_no_larger_than_a_backend_takes(tmp_path):
    from museum_mj.lab.sweep import plan

    backend_table.register("small", SmallBatches)
    try:
        grid_text = GRID.replace('"mujoco", "toy"', '"small"').replace(
            "episodes = 3", "episodes = 5"
        )
        (tmp_path / "small.toml").write_text(grid_text)
        grid = grids.load_grid(tmp_path / "small.toml")
        configs = grids.configurations(grid, grid.steps, None)
        tasks = plan(grid, configs, grid.modes, grid.backends, set())
        sizes = {b: [t.seeds for t in tasks if t.backend == b] for b in grid.backends}
        assert sizes == {"kinematic": [(0, 1, 2, 3, 4)], "small": [(0, 1), (2, 3), (4,)]}
        rows: list[dict] = []
        for task in tasks:
            rows += run_task(task)
        assert len(rows) == 10
    finally:
        backend_table.unregister("small")
