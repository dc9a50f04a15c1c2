"""Sweeps append rows, resume without repeating work, and report."""

import json

from museum_mj.lab.report import write_report
from museum_mj.lab.store import read_jsonl
from museum_mj.lab.sweep import grid_configs, run_sweep


def test_sweep_appends_resumes_and_reports(tmp_path):
    configs = grid_configs(("1t2r",), ("kinematic",))
    assert len(configs) == 6  # 2 groups x 3 modes
    assert run_sweep(configs, episodes=2, steps=50, out=tmp_path, workers=1) == 12
    rows = read_jsonl(tmp_path / "results.jsonl")
    assert len(rows) == 12
    assert {(r["mode"], r["group"]) for r in rows} == {(c.mode, c.group) for c in configs}
    # a rerun finds everything done; one more episode per configuration runs only those
    assert run_sweep(configs, episodes=2, steps=50, out=tmp_path, workers=1) == 0
    assert run_sweep(configs, episodes=3, steps=50, out=tmp_path, workers=1) == 6
    assert sorted(r["seed"] for r in read_jsonl(tmp_path / "results.jsonl")) == sorted(
        [0, 1, 2] * 6
    )
    report = write_report(tmp_path)
    assert report.exists() and (tmp_path / "waste_time.png").exists()
    table = json.loads((tmp_path / "summary.json").read_text())
    assert {t["episodes"] for t in table} == {3}


def test_torn_last_line_is_skipped(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text('{"a": 1}\n{"a": 2')
    assert read_jsonl(path) == [{"a": 1}]
