"""The benchmark runs in its quick mode and reports every figure (its speed is not tested)."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from museum_mj.engine import episodes as compiled_episodes
from museum_mj.lab import bench_twin
from museum_mj.lab.bench import paper_grid_minutes
from museum_mj.sim.scenario import Scenario

REQUIRED = {
    "raw_physics_steps_per_s",
    "thread_scaling",
    "pipeline_to_raw_physics_ratio",
    "kinematic_episode_steps_per_s",
    "render_fps",
    "paper_grid_minutes_mujoco",
    "paper_grid_minutes_kinematic",
    "machine",
    "compiled_twin",
}
TWIN = {
    "mode",
    "batch_episodes",
    "steps",
    "repeats",
    "results_equal",
    "episode_steps_per_s",
    "paper_grid_minutes_one_process",
    "first_call_s",
    "kernel_cache_dir",
    "kernel_cache_filled",
    "cold_first_call_s",
}


def positive(x):
    return isinstance(x, float) and math.isfinite(x) and x > 0


def test_quick_bench_json_is_complete(tmp_path):
    path = tmp_path / "results" / "bench.json"
    out = subprocess.run(
        [sys.executable, "-m", "museum_mj.bench", "--quick", "--json", "--out", str(path)],
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert json.loads(path.read_text()) == report  # --out: the same report, as a file
    assert list(path.parent.iterdir()) == [path]
    assert report.keys() >= REQUIRED
    raw = report["raw_physics_steps_per_s"]
    assert raw["1_thread"] > 0 and raw["2_threads"] > 0
    for key in REQUIRED - {"machine", "raw_physics_steps_per_s", "compiled_twin"}:
        assert positive(report[key]), key
    assert report["machine"]["cores"] >= 1 and report["machine"]["mujoco"]
    twin = report["compiled_twin"]
    assert twin.keys() == TWIN
    assert twin["results_equal"] is True and twin["mode"] == "learning"
    assert twin["batch_episodes"] == report["batch_episodes"]
    rates = twin["episode_steps_per_s"]
    assert rates.keys() == {"1t2r", "3t3r"}
    for r in rates.values():
        assert all(positive(r[k]) for k in ("reference", "compiled", "ratio"))
        assert r["ratio"] == pytest.approx(r["compiled"] / r["reference"])
    for engine, minutes in twin["paper_grid_minutes_one_process"].items():
        assert minutes == pytest.approx(
            paper_grid_minutes(rates["3t3r"][engine], rates["1t2r"][engine])
        )
    assert positive(twin["first_call_s"]) and isinstance(twin["kernel_cache_filled"], bool)
    assert twin["cold_first_call_s"] is None  # only with --cold-compile
    text = "\n".join(bench_twin.format_section(twin))
    assert text.startswith("compiled twin (issue 14, not yet the default)")
    assert "3t3r" in text and "1t2r" in text


def test_a_compiled_twin_that_differs_is_not_timed(monkeypatch):
    real = compiled_episodes.run_compiled_episodes
    timed = []
    monkeypatch.setattr(
        compiled_episodes, "run_compiled_episodes", lambda sc, mode, backend, seeds, steps: real(
            sc, mode, backend, seeds, steps)[::-1]  # the results of the wrong episodes
    )  # fmt: skip
    monkeypatch.setattr(bench_twin, "alternate", lambda *a: timed.append(a))
    with pytest.raises(bench_twin.TwinMismatch, match="1t2r learning"):
        bench_twin.compiled_twin(2, 5, 1, paper_grid_minutes)
    assert timed == []


def test_first_call_reports_the_kernel_cache_it_used(tmp_path):
    """The probe runs against the cache it is given: here a copy of this process's filled
    cache (Warp keeps one folder per version under it), since an empty one compiles ~10 s."""
    compiled_episodes.run_compiled_episodes(
        Scenario.preset("1t2r"), "apf", "kinematic", [0], 1
    )  # compiled now
    here = bench_twin.first_call("1t2r", "apf")
    assert here["kernel_cache_filled"]
    filled = Path(here["kernel_cache_dir"])
    shutil.copytree(filled, tmp_path / filled.name)
    probe = bench_twin.cold_first_call("1t2r", "apf", cache=str(tmp_path))
    used = Path(probe["kernel_cache_dir"])
    assert used == tmp_path / filled.name and not probe["kernel_cache_empty"]
    assert positive(probe["seconds"])
    assert sorted(e.name for e in used.iterdir()) == sorted(e.name for e in filled.iterdir())
