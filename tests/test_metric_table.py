"""Metrics as one table (`museum_mj.metric_table`), the report without physics, verdicts once.

- A toy metric registered here, and nowhere else, shows up in the rows of a reference-engine
  run, in the env's infos, in `run`'s summary and in the report's table, csv and summary;
  the toy counts the observed targets another way (`target_seen.any` over robots), so its
  value must equal the built-in `mean_targets_observed` of every row.
- Rows without it (written before it existed) still read; rows with it read after it is
  gone; a mistyped value of it is refused naming its key.
- The compiled engine, which has no accumulator for it, refuses in one line naming it and
  `--engine reference`.
- `python -m museum_mj.report` runs with mujoco and dm_control blocked from import.
- The report judges the claims once per (variant, backend[-engine]).
"""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from museum_mj import metric_table
from museum_mj.episode import resolve_engine, run_episodes
from museum_mj.lab import claims
from museum_mj.lab import report as lab_report
from museum_mj.lab.store import read_rows
from museum_mj.metric_table import Metric, registered, time_mean
from museum_mj.sim.scenario import ConfigError, Scenario

REPO = Path(__file__).resolve().parents[1]
STEPS = 150
SEEDS = [0, 1, 2]
TOY_KEY = "mean_targets_seen_any"


def _targets_seen_any(readings) -> np.ndarray:
    """(E,) targets within range of any robot, counted per target (not per observer)."""
    return readings.target_seen.any(axis=1).sum(axis=-1)


TOY = Metric(
    name="targets_seen_any",
    key=TOY_KEY,
    row_keys={TOY_KEY: "number >= 0"},
    label="toy targets seen",
    unit="",
    per_step=_targets_seen_any,
    sum_key="targets_seen_any_sum",
    finish=time_mean(TOY_KEY),
    note="Toy: targets seen by any robot.",
)


@pytest.fixture()
def toy():
    with registered(TOY) as m:
        yield m
    assert TOY not in metric_table.metrics()


def reference_rows(scenario: str = "3t3r", mode: str = "apf") -> list[dict]:
    sc = Scenario.preset(scenario)
    results = run_episodes(sc, mode, "kinematic", SEEDS, steps=STEPS, engine="reference")
    return [r.summary() for r in results]


def write_folder(folder: Path, rows: list[dict]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    text = "".join(json.dumps(r) + "\n" for r in rows)
    (folder / "results.jsonl").write_text(text)
    return folder


def test_toy_metric_is_in_every_row_and_equals_its_built_in_twin(toy):
    before = reference_rows()
    assert all(TOY_KEY in r for r in before)
    for r in before:
        # the same count, formed another way: equal to the last bit
        assert r[TOY_KEY] == r["mean_targets_observed"]
        assert 0.0 <= r[TOY_KEY] <= 3.0
    keys = list(before[0])
    assert keys.index(TOY_KEY) == keys.index("mean_unneeded_robots") + 1  # after the built-ins


def test_registering_a_metric_moves_no_built_in_value(toy):
    with_toy = reference_rows("1t2r", "learning")
    metric_table.unregister_metric(TOY.name)
    try:
        without = reference_rows("1t2r", "learning")
    finally:
        metric_table.register_metric(TOY)
    for a, b in zip(with_toy, without, strict=True):
        assert {k: v for k, v in a.items() if k != TOY_KEY} == b


def test_toy_metric_in_the_report_table_csv_and_summary(toy, tmp_path):
    rows = reference_rows()
    folder = write_folder(tmp_path / "out", rows)
    lab_report.write_report(folder)
    text = (folder / "REPORT.md").read_text()
    head = next(line for line in text.splitlines() if line.startswith("| variant |"))
    assert "| toy targets seen |" in head
    assert "Toy: targets seen by any robot." in text
    entry = json.loads((folder / "summary.json").read_text())["configurations"][0]
    values = [r[TOY_KEY] for r in rows]
    assert entry[TOY_KEY] == pytest.approx(np.mean(values))
    low, high = entry[f"{TOY_KEY}_ci95"]
    assert low <= entry[TOY_KEY] <= high
    assert entry[TOY_KEY] == entry["mean_targets_observed"]
    table = list(csv.DictReader(io.StringIO((folder / "summary.csv").read_text())))
    assert float(table[0][TOY_KEY]) == pytest.approx(entry[TOY_KEY], rel=1e-5)
    cell = f"{entry[TOY_KEY]:.2f} [{low:.2f}, {high:.2f}]"
    assert cell in text.split("## All configurations")[1]


def test_old_rows_without_the_metric_still_read_and_leave_its_cell_empty(toy, tmp_path):
    rows = [{k: v for k, v in r.items() if k != TOY_KEY} for r in reference_rows()]
    folder = write_folder(tmp_path / "old", rows)
    lab_report.write_report(folder)
    entry = json.loads((folder / "summary.json").read_text())["configurations"][0]
    assert TOY_KEY not in entry and "mean_free_robots" in entry
    line = next(
        line
        for line in (folder / "REPORT.md").read_text().splitlines()
        if line.startswith("| default |")
    )
    assert line.endswith("|  |  |")  # the toy's cell and the (1,1) draws: empty


def test_rows_with_the_metric_read_once_it_is_gone(tmp_path):
    with registered(TOY):
        rows = reference_rows()
    folder = write_folder(tmp_path / "gone", rows)
    lab_report.write_report(folder)
    assert TOY_KEY not in (folder / "REPORT.md").read_text()


def test_a_mistyped_value_of_a_registered_metric_is_refused_naming_it(toy, tmp_path):
    rows = reference_rows()
    rows[1][TOY_KEY] = "2.5"
    path = write_folder(tmp_path / "bad", rows) / "results.jsonl"
    with pytest.raises(ConfigError, match=f"line 2: {TOY_KEY}: must be"):
        read_rows(path)


def test_env_infos_and_run_summary_carry_the_toy(toy):
    from museum_mj.env import MuseumParallelEnv
    from museum_mj.run import format_summary

    env = MuseumParallelEnv(backend="kinematic", scenario="3t3r", max_steps=5)
    _, infos = env.reset(seed=0)
    assert all(info[TOY_KEY] == 0.0 for info in infos.values())
    for _ in range(5):
        _, _, _, _, infos = env.step({a: 1 for a in env.agents})
    for info in infos.values():
        assert info[TOY_KEY] == info["mean_targets_observed"]
    line = next(x for x in format_summary(reference_rows()[0]).splitlines() if "toy" in x)
    assert line.startswith("  toy targets seen  ")


def test_the_compiled_engine_refuses_a_metric_without_a_kernel(toy):
    for engine in (None, "compiled"):
        with pytest.raises(ConfigError) as err:
            resolve_engine("apf", engine)
        message = str(err.value)
        assert TOY.name in message and "--engine reference" in message
        assert "\n" not in message
    assert resolve_engine("apf", "reference") == "reference"
    from museum_mj.engine.episodes import run_compiled_episodes

    with pytest.raises(ConfigError, match=TOY.name):
        run_compiled_episodes(Scenario.preset("1t2r"), "apf", "kinematic", [0], steps=3)


def test_registering_refuses_clashes():
    for bad in (
        Metric(**{**TOY.__dict__, "name": "waste"}),
        Metric(**{**TOY.__dict__, "row_keys": {"mean_free_robots": "number"}}),
        Metric(**{**TOY.__dict__, "row_keys": {TOY_KEY: "a colour"}}),
        Metric(**{**TOY.__dict__, "aggregate": "median"}),
        Metric(**{**TOY.__dict__, "kernel": True}),
    ):
        with pytest.raises(ConfigError):
            metric_table.register_metric(bad)
    assert metric_table.metrics() == metric_table.BUILT_IN


# --- a synthetic sweep folder: two variants on both backends, fingerprints and configs.json


def synthetic_folder(folder: Path, engines: tuple[str, ...] = ("compiled",)) -> Path:
    rng = np.random.default_rng(0)
    rows, manifest = [], {}
    for v, variant in enumerate(("default", "wider")):
        for s, (scenario, group) in enumerate((("1t2r", "homogeneous"), ("3t3r", "homogeneous"))):
            fp = f"{v:08x}{s:08x}"
            manifest[fp] = {
                "variant": variant,
                "scenario": scenario,
                "group": group,
                "steps": 100,
                "overrides": {},
                "resolved": {},
            }
            for backend in ("kinematic", "mujoco"):
                for engine in engines:
                    for mode in claims.MODES:
                        for seed in range(4):
                            rows.append(
                                {
                                    "mode": mode,
                                    "backend": backend,
                                    "engine": engine,
                                    "scenario": scenario,
                                    "group": group,
                                    "seed": seed,
                                    "steps": 100,
                                    "control_dt": 0.032,
                                    "waste_time_s": float(rng.uniform(0, 3)),
                                    "mean_targets_observed": float(rng.uniform(0, 1)),
                                    "mean_free_robots": float(rng.uniform(0, 2)),
                                    "mean_unneeded_robots": float(rng.uniform(0, 2)),
                                    "fingerprint": fp,
                                    "grid": "synthetic",
                                    "variant": variant,
                                    "version": "0.2.0",
                                }
                            )
    write_folder(folder, rows)
    (folder / "configs.json").write_text(json.dumps(manifest))
    return folder


@pytest.mark.parametrize("engines", [("compiled",), ("compiled", "reference")])
def test_verdicts_are_judged_once_per_variant_and_backend(tmp_path, monkeypatch, engines):
    judged: list[tuple[str, str]] = []
    verdicts = claims.verdicts

    def counting(rows):
        judged.append((rows[0]["variant"], rows[0]["backend"]))
        return verdicts(rows)

    monkeypatch.setattr(claims, "verdicts", counting)
    folder = synthetic_folder(tmp_path / "out", engines)
    lab_report.write_report(folder)
    labels = [
        b if len(engines) == 1 else f"{b}-{e}" for b in ("kinematic", "mujoco") for e in engines
    ]
    assert sorted(judged) == sorted((v, b) for v in ("default", "wider") for b in labels)
    text = (folder / "REPORT.md").read_text()
    assert text.count("## Physics against the twin") == len(engines)
    assert "## Sensitivity: every claim under every variant" in text
    # the physics section's survival lines agree with the claims section's verdicts
    data = json.loads((folder / "summary.json").read_text())["claims"]
    for engine in engines:
        tail = "" if len(engines) == 1 else f"-{engine}"
        twin, real = data[f"default/kinematic{tail}"], data[f"default/mujoco{tail}"]
        for claim in claims.CLAIMS:
            if twin[claim][0] == real[claim][0] != claims.UNSURE:
                assert f"{twin[claim][0]} on both backends" in text


BLOCKED = """
import runpy, sys
sys.modules["mujoco"] = None
sys.modules["dm_control"] = None
sys.argv = ["museum_mj.report", sys.argv[1]]
try:
    runpy.run_module("museum_mj.report", run_name="__main__")
except SystemExit as done:
    loaded = sorted(m for m in sys.modules if m.startswith(("museum_mj.sim.backends", "warp")))
    print("loaded:", loaded)
    raise
"""


def test_report_runs_with_mujoco_and_dm_control_blocked(tmp_path):
    folder = synthetic_folder(tmp_path / "out")
    result = subprocess.run(
        [sys.executable, "-c", BLOCKED, str(folder)],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert "loaded: []" in result.stdout  # neither a backend nor the compiled engine
    assert (folder / "REPORT.md").is_file()
    assert "## Physics against the twin" in (folder / "REPORT.md").read_text()


def test_a_registered_metric_reaches_the_sweeps_worker_processes(toy):
    """Spawned workers start with the built-in table only; the sweep hands them its own, so
    their rows carry the registered metric as this process's would."""
    from dataclasses import replace

    from museum_mj.lab.grid import Configuration, fingerprint
    from museum_mj.lab.sweep import execute
    from museum_mj.lab.tasks import Task

    sc = replace(Scenario.preset("3t3r"), steps=STEPS)
    c = Configuration("default", sc, {}, fingerprint(sc))
    tasks = [Task(c, "apf", "kinematic", (s,), "toy", "reference") for s in SEEDS]
    rows: list[dict] = []
    execute(tasks, rows.extend, workers=2)
    assert sorted(r["seed"] for r in rows) == SEEDS
    by_seed = {r["seed"]: r for r in reference_rows()}
    for r in rows:
        assert r[TOY_KEY] == by_seed[r["seed"]][TOY_KEY] == r["mean_targets_observed"]


def test_a_metric_that_cannot_reach_a_worker_is_named_before_the_sweep_starts():
    from dataclasses import replace

    local = replace(TOY, name="local_toy", summary=lambda row: "x")  # a lambda: no pickle
    with registered(local), pytest.raises(ConfigError, match="metric local_toy: cannot reach"):
        metric_table.snapshot()
