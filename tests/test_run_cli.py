"""The command line, through a real subprocess: JSON output, results.jsonl, usage errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

KEYS = {
    "mode",
    "backend",
    "scenario",
    "group",
    "seed",
    "steps",
    "waste_steps",
    "waste_time_s",
    "mean_targets_observed",
    "mean_free_robots",
    "learned_weights",
    "video",
}


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "museum_mj.run", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_json_run_and_results_jsonl(tmp_path):
    out = tmp_path / "out"
    base = ["--steps", "300", "--json", "--out", str(out), "--backend", "kinematic"]
    first = run_cli(*base, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert "Traceback" not in first.stderr
    summary = json.loads(first.stdout.strip().splitlines()[-1])
    assert set(summary) >= KEYS
    assert summary["mode"] == "learning" and summary["backend"] == "kinematic"
    assert summary["scenario"] == "1t2r" and summary["group"] == "homogeneous"
    assert summary["seed"] == 0 and summary["steps"] == 300
    assert summary["video"] is None
    assert isinstance(summary["waste_steps"], int) and 0 <= summary["waste_steps"] <= 300
    assert summary["waste_time_s"] == pytest.approx(summary["waste_steps"] * 0.032)
    assert 0.0 <= summary["mean_targets_observed"] <= 1.0
    assert summary["mean_free_robots"] == pytest.approx(2.0 - summary["mean_targets_observed"])
    assert isinstance(summary["learned_weights"], list) and len(summary["learned_weights"]) == 2

    rows = (out / "results.jsonl").read_text().splitlines()
    assert len(rows) == 1 and json.loads(rows[0]) == summary
    name = "learning_1t2r_homogeneous_kinematic_seed0"
    assert json.loads((out / f"{name}.json").read_text()) == summary
    assert (out / f"{name}.npz").exists()
    assert not list(out.glob("*.part*"))

    second = run_cli(*base, "--mode", "apf", "--seed", "1", cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    s2 = json.loads(second.stdout.strip().splitlines()[-1])
    assert (s2["mode"], s2["seed"]) == ("apf", 1) and "learned_weights" not in s2
    rows = (out / "results.jsonl").read_text().splitlines()
    assert len(rows) == 2  # appended, not overwritten
    assert json.loads(rows[0]) == summary and json.loads(rows[1]) == s2


def test_config_override_is_applied(tmp_path):
    cfg = tmp_path / "short.toml"
    cfg.write_text("steps = 40\n[learning]\nreselect_steps = 7\n")
    res = run_cli(
        "--config",
        str(cfg),
        "--json",
        "--out",
        str(tmp_path / "o"),
        "--backend",
        "kinematic",
        "--mode",
        "apf",
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1])["steps"] == 40  # from the TOML


@pytest.mark.parametrize(
    "args",
    [
        ["--steps", "-1"],
        ["--steps", "0"],
        ["--mode", "nope"],
        ["--scenario", "9t9r"],
        ["--backend", "nope"],
        ["--seed", "-3"],
        ["--config", "missing.toml"],
        ["--config", "unknown_key.toml"],
        ["--config", "bad_section_key.toml"],
        ["--config", "not_toml.toml"],
        ["--steps", "ten"],
        ["--no-such-flag"],
    ],
)
def test_bad_arguments_exit_2_with_one_line(tmp_path, args):
    (tmp_path / "unknown_key.toml").write_text("no_such_field = 3\n")
    (tmp_path / "bad_section_key.toml").write_text("[apf]\nno_such_gain = 1.0\n")
    (tmp_path / "not_toml.toml").write_text("this is = = not toml\n")
    backend = [] if "--backend" in args else ["--backend", "kinematic"]
    res = run_cli(*args, "--out", str(tmp_path / "o"), *backend, cwd=tmp_path)
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("museum_mj.run: error:")
    assert res.stdout == ""
    assert not (tmp_path / "o" / "results.jsonl").exists()


@pytest.mark.parametrize(
    "case", ["out_is_a_file", "out_under_a_file", "config_is_a_dir", "config_not_utf8"]
)
def test_bad_paths_exit_2_with_one_line(tmp_path, case):
    (tmp_path / "afile").write_text("")
    (tmp_path / "adir").mkdir()
    (tmp_path / "latin1.toml").write_bytes(b"\xff\xfe steps = 3\n")
    args = {
        "out_is_a_file": ["--out", "afile"],
        "out_under_a_file": ["--out", "afile/sub"],
        "config_is_a_dir": ["--config", "adir", "--out", "o"],
        "config_not_utf8": ["--config", "latin1.toml", "--out", "o"],
    }[case]
    res = run_cli(*args, "--steps", "5", "--backend", "kinematic", cwd=tmp_path)
    assert "Traceback" not in res.stderr
    assert res.returncode == 2
    assert len(res.stderr.splitlines()) == 1


def _clean_gl_env() -> dict[str, str]:
    """This process's environment without any GL choice (museum_mj passes its own choice to
    child processes through _MUSEUM_MJ_GL_* variables)."""
    return {
        k: v
        for k, v in os.environ.items()
        if k != "MUJOCO_GL" and not k.startswith("_MUSEUM_MJ_GL")
    }


def test_video_without_gl_exits_2_before_the_episode_and_runs_without_video(tmp_path):
    # an invalid MUJOCO_GL stands for a machine with no usable GL backend
    env = {**_clean_gl_env(), "MUJOCO_GL": "nonsense"}
    common = ["--steps", "50", "--backend", "kinematic", "--out", str(tmp_path / "o")]
    res = subprocess.run(
        [sys.executable, "-m", "museum_mj.run", *common, "--video"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert "libegl1" in lines[0] and "libosmesa6" in lines[0]
    assert not (tmp_path / "o" / "results.jsonl").exists()  # failed before the episode
    res = subprocess.run(
        [sys.executable, "-m", "museum_mj.run", *common, "--json"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1])["video"] is None


def test_video_is_written_with_mujoco_gl_unset(tmp_path):
    env = _clean_gl_env()
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "museum_mj.run",
            "--steps",
            "200",
            "--json",
            "--out",
            str(tmp_path),
            "--video",
            "--video-every",
            "5",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    video = json.loads(res.stdout.strip().splitlines()[-1])["video"]
    assert video.endswith(".mp4") and Path(video).exists()
    assert not list(tmp_path.glob("*.part*"))
    import imageio.v3 as iio

    frames = iio.imread(video)
    assert frames.shape == (40, 480, 640, 3)
