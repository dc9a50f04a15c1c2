"""The engine through the lab: the grid's `engine`, --engine on run, sweep and bench, the
engine in every row, in the resume key and in the report's cells; rows written before the
compiled engine read as reference rows.

Everything runs in this process (`main(argv)`), on the kinematic backend, 20-step episodes.
Both engines run on the twin; `run` records a trace and steps a progress bar, so its
"compiled" case needs the compiled engine's per-step hooks.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from museum_mj.episode import ENGINES, resolve_engine
from museum_mj.lab import bench, grid, store, sweep
from museum_mj.lab.report import write_report
from museum_mj.lab.tasks import Task
from museum_mj.run import main as run_main
from museum_mj.sim.scenario import ConfigError, Scenario

REPO = Path(__file__).resolve().parents[1]
HALF = "policies_for_tests:HalfWeight"  # a plug-in policy (tests/policies_for_tests.py)
PLUGIN_REFUSED = "the compiled engine runs only the built-in modes"  # resolve_engine's words
RUN = ["--backend", "kinematic", "--steps", "20", "--json"]


def grid_file(folder: Path, *extra: str, modes: tuple[str, ...] = ("apf",)) -> Path:
    """A one-configuration grid: 1t2r homogeneous, 2 episodes of 20 steps on the twin."""
    path = folder / "g.toml"
    path.write_text(
        "\n".join(
            [
                'name = "g"',
                'scenarios = ["1t2r"]',
                'groups = ["homogeneous"]',
                f"modes = {json.dumps(list(modes))}",
                'backends = ["kinematic"]',
                "episodes = 2",
                "steps = 20",
                *extra,
            ]
        )
        + "\n"
    )
    return path


def sweep_main(folder: Path, *args: str, modes: tuple[str, ...] = ("apf",), extra=()) -> int:
    g = grid_file(folder, *extra, modes=modes)
    return sweep.main([str(g), "--out", str(folder / "out"), "--workers", "1", *args])


def rows_of(folder: Path) -> list[dict]:
    text = (folder / "out" / "results.jsonl").read_text()
    return [json.loads(line) for line in text.splitlines()]  # as written: no engine added


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err  # one line, no traceback
    return err[0]


# --- the grid file -------------------------------------------------------------------------


@pytest.mark.parametrize("engine", [*ENGINES, None])
def test_grid_engine_is_read(tmp_path, engine):
    extra = [] if engine is None else [f"engine = {json.dumps(engine)}"]
    assert grid.load_grid(grid_file(tmp_path, *extra)).engine == engine


@pytest.mark.parametrize("value", ['"warp"', '"Compiled"', "1", '["compiled"]', "true"])
def test_bad_grid_engine_is_one_line_naming_the_key(tmp_path, value):
    with pytest.raises(ConfigError, match=r"^grid\.engine: must be one of \['compiled', 'ref"):
        grid.load_grid(grid_file(tmp_path, f"engine = {value}"))


def test_bad_grid_engine_exits_2_before_anything_runs(tmp_path, capsys):
    assert sweep_main(tmp_path, extra=['engine = "warp"']) == 2
    assert "grid.engine" in error_line(capsys)
    assert not (tmp_path / "out").exists()


# --- --engine on the command lines ----------------------------------------------------------


@pytest.mark.parametrize("cli", ["run", "sweep", "bench"])
def test_unknown_engine_flag_exits_2(tmp_path, capsys, cli):
    argv = ["--engine", "warp"]
    if cli == "run":
        code = run_main([*RUN, "--out", str(tmp_path), *argv])
    elif cli == "sweep":
        code = sweep_main(tmp_path, *argv)
    else:
        code = bench.main(argv)
    assert code == 2
    assert "--engine" in error_line(capsys)
    assert not (tmp_path / "results.jsonl").exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize("engine", ENGINES)
def test_run_records_the_engine_it_was_asked_for(tmp_path, capsys, engine):
    assert run_main([*RUN, "--mode", "learning", "--engine", engine, "--out", str(tmp_path)]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    (row,) = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert printed["engine"] == row["engine"] == engine


def test_plugin_policy_with_compiled_engine_is_refused_everywhere(tmp_path, capsys):
    assert run_main([*RUN, "--mode", HALF, "--engine", "compiled", "--out", str(tmp_path)]) == 2
    assert PLUGIN_REFUSED in error_line(capsys)
    assert not (tmp_path / "results.jsonl").exists()
    for how in (["--engine", "compiled"], []):  # the flag, or the grid's engine
        extra = [] if how else ['engine = "compiled"']
        assert sweep_main(tmp_path, *how, modes=("apf", HALF), extra=extra) == 2
        assert PLUGIN_REFUSED in error_line(capsys)
        assert not (tmp_path / "out").exists()  # refused before the folder is made
    c = grid.configurations(grid.load_grid(grid_file(tmp_path)), 20)[0]
    with pytest.raises(ConfigError, match=PLUGIN_REFUSED):
        Task(c, HALF, "kinematic", (0,), "g", "compiled")


def test_plugin_policy_without_a_flag_runs_on_reference(tmp_path, capsys):
    assert run_main([*RUN, "--mode", HALF, "--out", str(tmp_path / "run")]) == 0
    assert store.read_jsonl(tmp_path / "run" / "results.jsonl")[0]["engine"] == "reference"
    assert sweep_main(tmp_path, "--no-report", modes=(HALF,)) == 0
    assert {r["engine"] for r in rows_of(tmp_path)} == {"reference"}


def test_bench_passes_its_engine_to_the_pipelines(monkeypatch, capsys):
    import museum_mj.episode

    asked = []
    monkeypatch.setattr(bench, "run_bench", lambda quick, cold_compile=False, **kw: kw)
    assert bench.main(["--engine", "reference", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"engine": "reference"}
    real = museum_mj.episode.run_episodes

    def spy(*args, engine=None, **kw):
        asked.append(engine)
        return real(*args, engine=engine, **kw)

    monkeypatch.setattr(museum_mj.episode, "run_episodes", spy)
    assert bench.pipeline(Scenario.preset("1t2r"), "kinematic", 2, 5, "reference") > 0
    assert asked == ["reference", "reference"]  # the warm-up and the timed run


# --- rows, resume and report ----------------------------------------------------------------


def test_resume_keeps_engines_apart_and_the_report_never_pools_them(tmp_path, capsys):
    assert sweep_main(tmp_path, "--engine", "reference", "--no-report") == 0
    assert sweep_main(tmp_path, "--engine", "reference", "--no-report") == 0  # all done
    assert len(rows_of(tmp_path)) == 2
    # reference rows of every seed exist, yet the compiled run skips none of them
    assert sweep_main(tmp_path, "--engine", "compiled", "--no-report") == 0
    assert sweep_main(tmp_path, "--no-report", extra=['engine = "compiled"']) == 0  # all done
    found = rows_of(tmp_path)
    assert sorted((r["engine"], r["seed"]) for r in found) == [
        ("compiled", 0), ("compiled", 1), ("reference", 0), ("reference", 1)
    ]  # fmt: skip
    assert len({r["fingerprint"] for r in found}) == 1  # the engine is not the configuration
    out = tmp_path / "out"
    write_report(out)
    summary = json.loads((out / "summary.json").read_text())
    cells = {(t["backend"], t["engine"]): t["episodes"] for t in summary["configurations"]}
    assert cells == {("kinematic", "compiled"): 2, ("kinematic", "reference"): 2}
    assert set(summary["claims"]) == {"default/kinematic-compiled", "default/kinematic-reference"}
    text = (out / "REPORT.md").read_text()
    for label in ("kinematic-compiled", "kinematic-reference"):
        assert f"| apf | {label} | 2 |" in text
    assert "--engine compiled" in text and "--engine reference" in text  # the rerun commands
    assert "engine" in (out / "summary.csv").read_text().splitlines()[0].split(",")


def test_rows_without_engine_read_and_report_as_reference_rows(tmp_path):
    assert sweep_main(tmp_path, "--engine", "reference", "--no-report") == 0
    new = tmp_path / "out"
    old = tmp_path / "old"
    old.mkdir()
    (old / "configs.json").write_text((new / "configs.json").read_text())
    lines = []
    for row in rows_of(tmp_path):
        del row["engine"]  # as every row before the compiled engine
        lines.append(json.dumps(row))
    (old / "results.jsonl").write_text("\n".join(lines) + "\n")
    found, _ = store.read_rows(old / "results.jsonl")
    assert [r["engine"] for r in found] == ["reference", "reference"]
    assert {store.row_key(r)[3] for r in found} == {"reference"}
    for folder in (new, old):
        write_report(folder)
    for name in ("summary.json", "summary.csv"):
        assert (old / name).read_text() == (new / name).read_text()
    text = (old / "REPORT.md").read_text().replace(str(old), str(new))
    assert text == (new / "REPORT.md").read_text()
    assert "engine" not in json.loads((old / "summary.json").read_text())["configurations"][0]
    assert "-reference" not in text  # one engine: labels as before
    # a sweep resuming the old rows with --engine reference finds every episode done
    committed = json.loads((old / "results.jsonl").read_text().splitlines()[0])
    done = {store.row_key(r) for r in found}
    assert (committed["fingerprint"], "apf", "kinematic", "reference", 0, 20) in done


def test_committed_rows_read_as_reference():
    # 0.1's paper grid, kept as it was: written long before the compiled engine
    path = REPO / "experiments" / "results" / "paper_0_1" / "results.jsonl"
    assert '"engine"' not in path.read_text()
    rows, _ = store.read_rows(path)
    assert {r["engine"] for r in rows} == {"reference"}


def test_a_row_with_an_unknown_engine_is_refused_naming_line_and_key(tmp_path):
    row = {
        "mode": "apf", "backend": "kinematic", "scenario": "1t2r", "group": "homogeneous",
        "seed": 0, "steps": 20, "waste_time_s": 0.0,
    }  # fmt: skip
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps(row) + "\n" + json.dumps({**row, "engine": "warp"}) + "\n")
    with pytest.raises(ConfigError, match=r"line 2: engine: must be one of \['compiled', 're"):
        store.read_rows(path)


def test_task_always_names_a_concrete_engine(tmp_path):
    c = grid.configurations(grid.load_grid(grid_file(tmp_path)), 20)[0]
    for mode in ("apf", "learning", HALF):
        task = Task(c, mode, "kinematic", (0,), "g")
        assert task.engine == resolve_engine(mode) and task.engine in ENGINES
    assert Task(c, "apf", "kinematic", (0,), "g", "reference").engine == "reference"
    g = replace(grid.load_grid(grid_file(tmp_path)), engine="compiled")
    done = {(c.fingerprint, "apf", "kinematic", "reference", s, 20) for s in g.seeds}
    (task,) = sweep.plan(g, [c], ("apf",), ("kinematic",), done)
    assert task.engine == "compiled" and task.seeds == (0, 1)
