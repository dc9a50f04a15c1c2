"""The report a researcher can trust: grouped by configuration fingerprint (never pooled),
rerun commands that reproduce their rows, user policies and many modes, one-line errors.

Sweeps here are tiny (kinematic, 3 targets + 3 robots, 300 steps, 2 episodes) and run, like
the report, as `python -m ...` subprocesses in tmp_path.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TESTS = REPO / "tests"
HALF = "policies_for_tests:HalfWeight"
DOUBLE = "policies_for_tests:DoubleWeight"
TIMEOUT = 90  # s, for any one command
GRID = """name = "variants"
scenarios = ["3t3r"]
groups = ["homogeneous"]
modes = ["apf", "learning"]
backends = ["kinematic"]
episodes = 2
steps = 300

[variants.a]

[variants.b]
sensing_range = 0.6
"""


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(REPO), str(TESTS)])
    return e


def museum(module: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", f"museum_mj.{module}", *map(str, args)],
        cwd=cwd,
        env=env(),
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )


def report(folder: Path, cwd: Path) -> subprocess.CompletedProcess:
    return museum("report", folder, cwd=cwd)


def rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def one_error_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    return lines[0]


def part_files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if ".part" in p.name]


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    """A sweep of two variants (a: the preset; b: sensing_range 0.6), no report yet."""
    base = tmp_path_factory.mktemp("swept")
    (base / "variants.toml").write_text(GRID)
    result = museum(
        "sweep", "variants.toml", "--out", "out", "--workers", "2", "--no-report", cwd=base
    )
    assert result.returncode == 0, result.stderr
    return base / "out"


@pytest.fixture(scope="module")
def reported(swept) -> Path:
    result = report(swept, swept.parent)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("REPORT.md")
    return swept


# 9. Grouped by fingerprint; the rerun commands reproduce their rows.


def test_variants_are_separate_entries_never_pooled(reported):
    found = rows(reported / "results.jsonl")
    by_variant = {r["variant"]: r["fingerprint"] for r in found}
    assert set(by_variant) == {"a", "b"} and by_variant["a"] != by_variant["b"]
    table = json.loads((reported / "summary.json").read_text())["configurations"]
    assert sorted((t["variant"], t["mode"]) for t in table) == [
        ("a", "apf"),
        ("a", "learning"),
        ("b", "apf"),
        ("b", "learning"),
    ]
    for t in table:
        mine = [r for r in found if r["fingerprint"] == t["fingerprint"] and r["mode"] == t["mode"]]
        assert t["fingerprint"] == by_variant[t["variant"]]
        assert t["episodes"] == len(mine) == 2
        for name in ("waste_time_s", "mean_targets_observed", "mean_free_robots"):
            assert t[name] == pytest.approx(sum(r[name] for r in mine) / len(mine), abs=1e-12)
    apf = {t["variant"]: t["mean_targets_observed"] for t in table if t["mode"] == "apf"}
    assert apf["a"] != apf["b"], "the variants must differ, or pooling would go unseen"
    text = (reported / "REPORT.md").read_text()
    for fp in by_variant.values():
        assert fp in text


def _reruns(folder: Path) -> dict[tuple[str, str], str]:
    """(variant, mode) -> the command REPORT.md prints to rerun its first episode."""
    text = (folder / "REPORT.md").read_text()
    section = text.split("## Rerun one episode", 1)[1]
    out = {}
    for line in section.splitlines():
        if line.startswith("- `") and "python -m museum_mj.run" in line:
            variant = line.split("`")[1]
            command = line.rsplit("`", 2)[1]
            mode = command.split("--mode ")[1].split()[0]
            out[(variant, mode)] = command
    return out


def test_rerun_commands_of_variant_b_reproduce_its_rows(reported, tmp_path):
    reruns = _reruns(reported)
    assert set(reruns) == {("a", "apf"), ("a", "learning"), ("b", "apf"), ("b", "learning")}
    assert "--config" not in reruns[("a", "apf")]
    found = rows(reported / "results.jsonl")
    fp_b = next(r["fingerprint"] for r in found if r["variant"] == "b")
    for mode in ("apf", "learning"):
        command = shlex.split(reruns[("b", mode)])
        assert command[:3] == ["python", "-m", "museum_mj.run"]
        config = command[command.index("--config") + 1]
        assert config == f"configs/{fp_b}.toml" and (reported / config).is_file()
        seed = int(command[command.index("--seed") + 1])
        out = tmp_path / f"rerun_{mode}"
        result = subprocess.run(
            [sys.executable, *command[1:], "--out", str(out)],
            cwd=reported,
            env=env(),
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
        )
        assert result.returncode == 0, result.stderr
        again = json.loads(result.stdout.splitlines()[-1])
        (row,) = [
            r for r in found if r["fingerprint"] == fp_b and r["mode"] == mode and r["seed"] == seed
        ]
        for name in ("waste_steps", "mean_targets_observed", "mean_free_robots"):
            assert again[name] == row[name], (mode, name)
    assert not list(reported.glob("out")), "the reruns wrote into the report folder"


def test_report_is_repeatable(reported, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(reported, folder)
    first = (folder / "summary.json").read_text()
    assert report(folder, tmp_path).returncode == 0
    assert (folder / "summary.json").read_text() == first
    assert not part_files(folder)


def test_torn_tail_is_left_out_and_noted(reported, tmp_path):
    folder = tmp_path / "torn"
    shutil.copytree(reported, folder)
    store = folder / "results.jsonl"
    whole = store.read_bytes()
    store.write_bytes(whole + b'{"mode": "apf", "backend": "kinem')
    result = report(folder, tmp_path)
    assert result.returncode == 0, result.stderr
    assert "torn" in (folder / "REPORT.md").read_text()
    table = json.loads((folder / "summary.json").read_text())["configurations"]
    assert sum(t["episodes"] for t in table) == 8
    assert store.read_bytes() == whole + b'{"mode": "apf", "backend": "kinem'  # read only


# 8. A researcher's policies in the report, with five modes.


def test_user_policies_and_five_modes_in_the_report(tmp_path):
    (tmp_path / "modes.toml").write_text(
        'name = "modes"\nscenarios = ["1t2r", "3t3r"]\ngroups = ["homogeneous"]\n'
        'backends = ["kinematic"]\nepisodes = 2\nsteps = 200\n'
    )
    modes = ["apf", "all-adjust", "learning", HALF, DOUBLE]
    sweep = museum(
        "sweep", "modes.toml", "--out", "out", "--workers", "2", "--modes", *modes, cwd=tmp_path
    )
    assert sweep.returncode == 0, sweep.stderr
    result = report(tmp_path / "out", tmp_path)
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    table = summary["configurations"]
    assert {t["mode"] for t in table} == set(modes)
    assert all(t["episodes"] == 2 for t in table) and len(table) == 10
    text = (tmp_path / "out" / "REPORT.md").read_text()
    for mode in (HALF, DOUBLE):
        assert f"| {mode} |" in text, mode  # in the table
        assert f"--mode {mode} " in text, mode  # and its rerun command
    for figure in ("waste_time.png", "cooperation_3t3r.png"):
        assert (tmp_path / "out" / figure).stat().st_size > 0
    assert not part_files(tmp_path / "out")


# 7. Bad inputs: exit 2, one line, no traceback.


@pytest.mark.parametrize(
    "content",
    [b"42\n", b"{}\n", b"\xff\xfe\xfa\n", b'{"mode": "apf"}\n', b"42"],
    ids=["42", "empty-object", "not-utf8", "partial-row", "only-a-torn-line"],
)
def test_results_that_are_not_rows_exit_2(tmp_path, content):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "results.jsonl").write_bytes(content)
    one_error_line(report(tmp_path / "out", tmp_path))
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["results.jsonl"]


@pytest.mark.parametrize("case", ["empty-folder", "missing-folder", "a-file", "results-folder"])
def test_nothing_to_report_exits_2(tmp_path, case):
    target = tmp_path / "target"
    if case == "empty-folder":
        target.mkdir()
    elif case == "a-file":
        target.write_text("not a folder\n")
    elif case == "results-folder":
        (target / "results.jsonl").mkdir(parents=True)
    one_error_line(report(target, tmp_path))
    if case == "missing-folder":
        assert not target.exists()


def test_report_arguments():
    help_ = museum("report", "--help", cwd=REPO)
    assert help_.returncode == 0, help_.stderr
    assert help_.stdout.startswith("usage:") and "no results" not in help_.stdout
    one_error_line(museum("report", cwd=REPO))
    one_error_line(museum("report", "a", "b", cwd=REPO))
    one_error_line(museum("report", "--bogus", cwd=REPO))


@pytest.mark.parametrize(
    "blocked", ["summary.json", "summary.csv", "REPORT.md", "cooperation_3t3r_b.png", "configs"]
)
def test_unwritable_output_exits_2_and_leaves_no_part_file(reported, tmp_path, blocked):
    """Root writes through chmod, so an output is blocked by a folder (or, for the configs
    folder, a file) standing where it must go."""
    folder = tmp_path / "blocked"
    shutil.copytree(reported, folder)
    target = folder / blocked
    if target.is_dir():
        shutil.rmtree(target)
        target.write_text("a file where the configs folder goes\n")
    else:
        target.unlink()
        (target / "inside").mkdir(parents=True)
    before = (folder / "results.jsonl").read_bytes()
    line = one_error_line(report(folder, tmp_path))
    assert ".part" not in line, f"the message names a temporary file: {line}"
    assert not part_files(folder)
    assert (folder / "results.jsonl").read_bytes() == before
