"""The joint map: its design, its grid, its indices, its error control and its report.

The report runs on a real folder: one Morris trajectory (7 readings) swept for 2 episodes x
300 steps on the twin, small enough for seconds and real enough to cross every path.
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from museum_mj.lab.grid import configurations, load_grid
from museum_mj.lab.jointmap import KEYS, SPACE, design, write_grid
from museum_mj.lab.jointmap import __main__ as jointmap
from museum_mj.lab.jointmap import report as jointmap_report
from museum_mj.lab.jointmap.report import (
    benjamini_hochberg,
    design_kind,
    holm,
    indices,
    reading_statistics,
)
from museum_mj.sim.scenario import ConfigError

REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def matrix(readings: list[dict[str, float]]) -> np.ndarray:
    return np.array([[r[k] for k in KEYS] for r in readings])


def test_design_is_deterministic_inside_the_ranges_and_large_enough():
    a, b, other = design("morris", 128, 3), design("morris", 128, 3), design("morris", 128, 4)
    assert a == b and a != other
    assert len(a) >= 128 and len(a) % (len(SPACE) + 1) == 0
    for reading in a + design("sobol", 128, 3):
        for c in SPACE:
            assert c.low <= reading[c.key] <= c.high
    assert len({tuple(r.values()) for r in a}) == len(a)  # no reading twice
    assert design_kind(matrix(a)) == "morris"
    assert design_kind(matrix(design("sobol", 128, 3))) == "sobol"
    assert design_kind(matrix(a)[::-1][1:]) == ""


@pytest.mark.parametrize("bad", [("grid", 128), ("morris", 0), ("morris", True)])
def test_design_refuses_bad_arguments(bad):
    with pytest.raises(ConfigError):
        design(*bad)


def test_grid_loads_with_distinct_configurations_and_the_readings_values(tmp_path):
    readings = design("morris", 128, 0)
    path = tmp_path / "jointmap.toml"
    n = write_grid(path, readings, header="a header\nof two lines")
    assert path.read_text().startswith("# a header\n# of two lines\n")
    grid = load_grid(path)
    configs = configurations(grid, grid.steps)
    assert n == len(configs) == 4 * (len(readings) + 1)  # and the default reading
    assert len({c.fingerprint for c in configs}) == len(configs)
    assert grid.backends == ("kinematic",) and grid.episodes == 40 and grid.steps == 20000
    assert list(grid.variants)[0] == "default" and grid.variants["default"] == {}
    for c in configs:
        if c.variant == "default":
            continue
        reading = readings[int(c.variant[1:])]
        for choice in SPACE:
            got = getattr(getattr(c.scenario, choice.section), choice.field)
            assert got == pytest.approx(reading[choice.key])
    flat = [c for c in configs if c.scenario.apf.target_fade == c.scenario.sensing_range]
    assert flat and all("target_fade" not in c.overrides.get("apf", {}) for c in flat)


def test_the_committed_grid_is_the_one_its_header_command_makes(tmp_path):
    committed = REPO / "experiments" / "jointmap.toml"
    made = tmp_path / "jointmap.toml"
    assert jointmap.main(["design", "--out", str(made), "--n", "128", "--seed", "0"]) == 0
    body = [line for line in made.read_text().splitlines() if not line.startswith("#")]
    assert body == [line for line in committed.read_text().splitlines() if not line.startswith("#")]


def test_morris_indices_find_the_one_choice_a_model_uses():
    readings = design("morris", 128, 1)
    x = matrix(readings)
    first = SPACE[0]
    y = 3 * (x[:, 0] - first.low) / (first.high - first.low)  # 3 across x0's range, x1.. unused
    si = indices("morris", x, y)
    # linear: every elementary effect is 3 (to the 6 decimals the grid file keeps)
    assert si["mu_star"][0] == pytest.approx(3.0, rel=1e-4)
    assert si["sigma"][0] == pytest.approx(0.0, abs=1e-4)
    assert max(si["mu_star"][1:]) == pytest.approx(0.0, abs=1e-12)
    y[: len(SPACE) + 1] = np.nan  # a trajectory with a missing reading is left out, not used
    assert indices("morris", x, y)["mu_star"][0] == pytest.approx(3.0, rel=1e-4)


def test_sobol_indices_find_the_one_choice_a_model_uses():
    readings = design("sobol", 1024, 2)
    x = matrix(readings)
    si = indices("sobol", x, x[:, 0] + 0.0 * x[:, 1])
    assert si["ST"][0] == pytest.approx(1.0, abs=0.05)
    assert max(abs(v) for v in si["ST"][1:]) < 0.01


def test_holm_and_benjamini_hochberg_on_known_p_values():
    p = [0.01, 0.04, 0.03, 0.005]
    assert holm(p) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert benjamini_hochberg(p) == pytest.approx([0.02, 0.04, 0.04, 0.02])
    assert holm([0.5, math.nan]) == pytest.approx([1.0, 1.0])  # NaN (no test) counts as 1
    assert holm([0.9, 0.8]) == pytest.approx([1.0, 1.0])  # never above 1
    assert holm([0.2, 0.01]) == pytest.approx([0.2, 0.02])


def rows_for(waste: dict[str, list[float]], free: dict[str, list[float]]) -> list[dict]:
    """Hand-made rows: 1t2r waste and 3t3r free robots per mode, seeds 0.."""
    out = []
    for group in ("homogeneous", "heterogeneous"):
        for mode in ("apf", "all-adjust", "learning"):
            for s, (w, f) in enumerate(zip(waste[mode], free[mode], strict=True)):
                base = {"mode": mode, "group": group, "seed": s, "backend": "kinematic"}
                out.append({**base, "scenario": "1t2r", "waste_time_s": w})
                out.append(
                    {**base, "scenario": "3t3r", "mean_free_robots": f, "mean_targets_observed": 2}
                )
    return out


def test_reading_statistics_follow_the_paired_differences():
    noise = [0.0, 1.0, -1.0, 0.5, -0.5]
    waste = {
        "apf": [300 + e for e in noise],
        "all-adjust": [200 - e for e in noise],
        "learning": [100 + 2 * e for e in noise],
    }
    free = {"apf": [0.1] * 5, "all-adjust": [0.1] * 5, "learning": [0.3] * 5}
    st, _ = reading_statistics(rows_for(waste, free))
    assert st["C1"].value == pytest.approx(100.0) and st["C1"].p < 1e-3
    assert st["C1"].verdict == "reproduced"
    assert st["C4"].value == 0 and st["C4"].p == 0 and st["C4"].verdict == "reproduced"
    assert st["C5"].value == pytest.approx(0.0) and st["C5"].p == 1.0  # A = P seed by seed
    assert st["C5"].verdict == "not reproduced"
    assert math.isnan(st["C2"].value) and st["C2"].verdict == "inconclusive"  # no draws


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("jointmap")
    readings = design("morris", len(SPACE) + 1, 5)  # one trajectory
    write_grid(base / "grid.toml", readings, episodes=2, steps=300)
    result = subprocess.run(
        [sys.executable, "-m", "museum_mj.sweep", "grid.toml", "--out", "out", "--workers", "1"]
        + ["--no-report"],
        cwd=base,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    return base / "out"


def test_report_on_a_real_folder(swept):
    path = jointmap_report.write_jointmap(swept)
    text = path.read_text()
    for claim in ("C1", "C2", "C3", "C4", "C5"):
        assert f"| {claim} |" in text
    assert "design read back as morris" in text
    assert "## The default reading, for reference" in text
    with open(swept / "jointmap.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [r["variant"] for r in table] == [f"r{i:03d}" for i in range(len(SPACE) + 1)]
    for r in table:
        for c in ("C1", "C2", "C3", "C4", "C5"):
            p, q = float(r[f"{c}_p"]), float(r[f"{c}_p_holm"])
            assert math.isnan(p) or 0 <= p <= q <= 1 or q == 1
    for name in ("jointmap_scatter.png", "jointmap_indices.png"):
        assert (swept / name).read_bytes()[:8] == PNG_MAGIC


def test_a_reading_without_rows_keeps_the_design_and_has_no_statistics(swept, tmp_path):
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "configs.json").write_text((swept / "configs.json").read_text())
    lines = (swept / "results.jsonl").read_text().splitlines(keepends=True)
    (partial / "results.jsonl").write_text("".join(x for x in lines if '"r003"' not in x))
    result = jointmap_report.analyse(partial)
    assert result["kind"] == "morris"
    missing = next(e for e in result["table"] if e["variant"] == "r003")
    assert all(math.isnan(s.value) for s in missing["stats"].values())
    assert not any(missing["holds"].values())
    assert all(not si for si in result["indices"].values())  # the one trajectory is broken


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "museum_mj.lab.jointmap", *args],
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"},
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    "args",
    [
        ("design", "--out", "{tmp}/g.toml", "--n", "0"),
        ("design", "--out", "{tmp}/g.toml", "--n", "many"),
        ("design", "--out", "{tmp}/g.toml", "--method", "latin"),
        ("design", "--out", "{tmp}", "--n", "8"),
        ("report", "{tmp}/nowhere"),
        ("report", "{tmp}"),
        ("frobnicate",),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, args):
    res = run(*(a.format(tmp=tmp_path) for a in args))
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert (
        len(lines) == 1 and "museum_mj.lab.jointmap" in lines[0] and "Traceback" not in res.stderr
    )
