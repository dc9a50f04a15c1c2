"""The benchmark runs in its quick mode and reports every figure (its speed is not tested)."""

import json
import math
import subprocess
import sys

REQUIRED = {
    "raw_physics_steps_per_s",
    "thread_scaling",
    "pipeline_to_raw_physics_ratio",
    "kinematic_episode_steps_per_s",
    "render_fps",
    "paper_grid_minutes_mujoco",
    "paper_grid_minutes_kinematic",
    "machine",
}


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
    for key in REQUIRED - {"machine", "raw_physics_steps_per_s"}:
        assert isinstance(report[key], float) and math.isfinite(report[key]) and report[key] > 0, (
            key
        )
    assert report["machine"]["cores"] >= 1 and report["machine"]["mujoco"]
