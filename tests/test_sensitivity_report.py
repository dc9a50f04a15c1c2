"""A tiny sensitivity grid end to end: `python -m museum_mj.sweep` then the report's numbers
and verdicts checked against the rows.

The grid: 1 target + 2 robots and 3 targets + 3 robots, both groups, the three controllers,
3 episodes of 600 steps on the kinematic twin, under four variants (the default reading, the
all-adjust decrease ratio at 0.5 and 0.8, and the per-step rule): 144 episodes, about 15 s on
one core. Every figure of summary.json is recomputed here from results.jsonl with numpy and
scipy; the verdicts are those of `claims.verdicts` on each variant's rows. Then the
sensitivity map and the physics table on synthetic rows whose verdicts are known.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from museum_mj.lab import claims, physics, sensitivity

REPO = Path(__file__).resolve().parents[1]
VARIANTS = ("default", "awdr_050", "awdr_080", "per_step")
EPISODES, STEPS = 3, 600
GRID = f"""name = "tiny_sensitivity"
scenarios = ["1t2r", "3t3r"]
groups = ["homogeneous", "heterogeneous"]
modes = ["apf", "all-adjust", "learning"]
backends = ["kinematic"]
episodes = {EPISODES}
first_seed = 0
steps = {STEPS}

[variants.default]

[variants.awdr_050]
all_adjust = {{ decrease_ratio = 0.5 }}

[variants.awdr_080]
all_adjust = {{ decrease_ratio = 0.8 }}

[variants.per_step]
all_adjust = {{ rule = "per-step" }}
"""
METRICS = ("waste_time_s", "mean_targets_observed", "mean_free_robots", "mean_unneeded_robots")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("sensitivity")
    (base / "grid.toml").write_text(GRID)
    result = subprocess.run(
        [sys.executable, "-m", "museum_mj.sweep", "grid.toml", "--out", "out", "--workers", "1"],
        cwd=base,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    return base / "out"


@pytest.fixture(scope="module")
def rows(swept) -> list[dict]:
    return [json.loads(line) for line in (swept / "results.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def summary(swept) -> dict:
    return json.loads((swept / "summary.json").read_text())


def t_interval(values) -> tuple[float, float, float]:
    a = np.asarray(values, dtype=float)
    half = sps.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a))
    return float(a.mean()), float(a.mean() - half), float(a.mean() + half)


def wilson(k: int, n: int) -> tuple[float, float, float]:
    z = sps.norm.ppf(0.975)
    p = k / n
    centre = (k + z * z / 2) / (n + z * z)
    half = z * math.sqrt(n) / (n + z * z) * math.sqrt(p * (1 - p) + z * z / (4 * n))
    return p, max(0.0, centre - half), min(1.0, centre + half)


def test_rows_cover_the_grid_once(rows):
    keys = {(r["variant"], r["scenario"], r["group"], r["mode"], r["seed"]) for r in rows}
    assert len(rows) == len(keys) == len(VARIANTS) * 2 * 2 * 3 * EPISODES
    assert {r["variant"] for r in rows} == set(VARIANTS)
    assert {r["backend"] for r in rows} == {"kinematic"}
    assert {r["steps"] for r in rows} == {STEPS}
    # one fingerprint per (variant, scenario, group), shared by the modes
    fingerprints = defaultdict(set)
    for r in rows:
        fingerprints[(r["variant"], r["scenario"], r["group"])].add(r["fingerprint"])
    assert all(len(f) == 1 for f in fingerprints.values())
    assert len({next(iter(f)) for f in fingerprints.values()}) == len(VARIANTS) * 4


def test_summary_means_and_draw_rates_match_the_rows(rows, summary):
    cells = defaultdict(list)
    for r in rows:
        cells[(r["fingerprint"], r["mode"], r["backend"])].append(r)
    table = summary["configurations"]
    assert len(table) == len(cells) == len(VARIANTS) * 4 * 3
    for entry in table:
        mine = cells[(entry["fingerprint"], entry["mode"], entry["backend"])]
        assert entry["episodes"] == len(mine) == EPISODES
        first = mine[0]
        for key in ("variant", "scenario", "group"):
            assert entry[key] == first[key]
        assert entry["steps"] == STEPS
        for name in METRICS:
            mean, low, high = t_interval([r[name] for r in mine])
            assert entry[name] == pytest.approx(mean, abs=1e-9), (entry, name)
            assert entry[f"{name}_ci95"] == pytest.approx([low, high], abs=1e-9), (entry, name)
        decided = [r["draw_11"] for r in mine if r.get("draw_11") is not None]
        if decided:
            rate, low, high = wilson(sum(decided), len(decided))
            assert entry["decided_11"] == len(decided)
            assert entry["draw_rate"] == pytest.approx(rate)
            assert entry["draw_rate_ci95"] == pytest.approx([low, high], abs=1e-12)
        else:
            assert "draw_rate" not in entry and "decided_11" not in entry
    # default first, then the other variants by name (the report's order)
    order = list(dict.fromkeys(e["variant"] for e in table))
    assert order == ["default", "awdr_050", "awdr_080", "per_step"]


def test_summary_csv_repeats_summary_json(swept, summary):
    with (swept / "summary.csv").open() as f:
        table = list(csv.DictReader(f))
    assert len(table) == len(summary["configurations"])
    for line, entry in zip(table, summary["configurations"], strict=True):
        assert line["fingerprint"] == entry["fingerprint"] and line["mode"] == entry["mode"]
        assert float(line["waste_time_s"]) == pytest.approx(entry["waste_time_s"], rel=1e-5)
        low, high = map(float, line["mean_free_robots_ci95"].split())
        assert [low, high] == pytest.approx(entry["mean_free_robots_ci95"], rel=1e-5, abs=1e-9)


def test_claim_verdicts_are_those_of_each_variants_rows(rows, summary):
    assert set(summary["claims"]) == {f"{v}/kinematic" for v in VARIANTS}
    for variant in VARIANTS:
        mine = [r for r in rows if r["variant"] == variant]
        expected = {v.claim: [v.verdict, v.statistic] for v in claims.verdicts(mine)}
        assert summary["claims"][f"{variant}/kinematic"] == expected


def test_claims_rows_agree_with_the_rows_themselves(rows, summary):
    """Two figures of the statistic strings recomputed from the rows, not from claims.py."""
    default = [r for r in rows if r["variant"] == "default"]
    c1 = summary["claims"]["default/kinematic"]["C1"][1]
    for group in ("homogeneous", "heterogeneous"):
        means = {
            m: np.mean(
                [
                    r["waste_time_s"]
                    for r in default
                    if (r["scenario"], r["group"], r["mode"]) == ("1t2r", group, m)
                ]
            )
            for m in claims.MODES
        }
        assert (
            f"{group[:3]}: L {means['learning']:.0f}, A {means['all-adjust']:.0f}, "
            f"P {means['apf']:.0f} s"
        ) in c1
    c4 = summary["claims"]["default/kinematic"]["C4"][1]
    for mode in claims.MODES:
        pooled = [
            r["mean_targets_observed"]
            for r in default
            if r["scenario"] == "3t3r" and r["mode"] == mode
        ]
        assert len(pooled) == 2 * EPISODES
        assert f"{mode} {np.mean(pooled):.2f} (paper" in c4


def sensitivity_table(report: str) -> dict[str, list[str]]:
    """variant -> [changes, C1 cell, ..., C5 cell] from the report's sensitivity table."""
    lines = report.splitlines()
    start = lines.index("| variant | changes | C1 | C2 | C3 | C4 | C5 |")
    out = {}
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        out[cells[0]] = cells[1:]
    return out


def test_report_names_every_claim_and_variant(swept, rows, summary):
    report = (swept / "REPORT.md").read_text()
    for claim, text in claims.CLAIMS.items():
        assert f"**{claim} " in report  # the default reading's verdict lines
        assert f"- **{claim}** ({text}): " in report  # the sensitivity section's lines
    table = sensitivity_table(report)
    assert list(table) == list(VARIANTS)
    for variant, cells in table.items():
        got = summary["claims"][f"{variant}/kinematic"]
        verdicts = [c.split(":")[0] for c in cells[1:]]
        assert verdicts == [got[c][0] for c in claims.CLAIMS], (variant, cells)
    assert table["default"][0] == "-"
    assert table["awdr_050"][0] == "all_adjust.decrease_ratio: 0.95 -> 0.5"
    assert table["awdr_080"][0] == "all_adjust.decrease_ratio: 0.95 -> 0.8"
    assert table["per_step"][0] == "all_adjust.rule: 'per-encounter' -> 'per-step'"
    assert "![sensitivity_map_kinematic.png](sensitivity_map_kinematic.png)" in report
    assert "![all_adjust_ratio_kinematic.png](all_adjust_ratio_kinematic.png)" in report


@pytest.mark.parametrize(
    "name", ["sensitivity_map_kinematic.png", "all_adjust_ratio_kinematic.png"]
)
def test_sensitivity_figures_are_valid_pngs(swept, name):
    import matplotlib.image

    path = swept / name
    assert path.read_bytes()[:8] == PNG_MAGIC
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert image.std() > 0  # not a blank canvas
    assert not list(swept.glob("*.part*"))


# The map and the physics section on synthetic rows whose verdicts are known.


def synthetic(variant: str, backend: str, reverse: bool = False) -> list[dict]:
    """Rows of every claim's cells; C1 (waste) is reproduced, or reversed when `reverse`."""
    rng = np.random.default_rng(5)
    order = {"learning": 100.0, "all-adjust": 200.0, "apf": 300.0}
    if reverse:
        order = {"learning": 300.0, "all-adjust": 200.0, "apf": 100.0}
    out = []
    for group in ("homogeneous", "heterogeneous"):
        for mode, waste in order.items():
            for s in range(10):
                out.append(
                    {
                        "variant": variant,
                        "backend": backend,
                        "scenario": "1t2r",
                        "group": group,
                        "mode": mode,
                        "seed": s,
                        "waste_time_s": waste + rng.normal(0, 5),
                        "mean_targets_observed": 0.9,
                        "mean_free_robots": 0.5,
                    }
                )
    return out


def test_claims_matrix_and_where_lines_follow_the_verdicts():
    rows = synthetic("default", "kinematic") + synthetic("flipped", "kinematic", reverse=True)
    rows += synthetic("default", "mujoco", reverse=True)  # another backend: not mixed in
    matrix = sensitivity.claims_matrix(rows, "kinematic")
    assert [v.verdict for v in matrix["default"]][0] == claims.REPRODUCED
    assert [v.verdict for v in matrix["flipped"]][0] == claims.FAILED
    assert all(v.verdict == claims.UNSURE for v in matrix["default"][1:])
    lines = sensitivity.where_lines(matrix)
    assert lines[0].startswith("- **C1** (")
    assert lines[0].endswith("reproduced under default; not reproduced under flipped.")
    assert lines[1].endswith("inconclusive under default, flipped.")
    table = sensitivity.matrix_markdown(matrix, {"flipped": "x: 1 -> 2"})
    body = table.splitlines()[2:]
    for line, variant, changes, verdict in (
        (body[0], "default", "-", "reproduced"),
        (body[1], "flipped", "x: 1 -> 2", "not reproduced"),
    ):
        short = " ".join(waste_means(rows, variant, g) for g in ("homogeneous", "heterogeneous"))
        assert line.startswith(f"| {variant} | {changes} | {verdict}: {short} | inconclusive: ")


def waste_means(rows: list[dict], variant: str, group: str) -> str:
    """'L/A/P' mean waste of the kinematic rows, as a map cell of C1 shows it."""
    means = []
    for mode in ("learning", "all-adjust", "apf"):
        cell = ("kinematic", variant, group, mode)
        values = [
            r["waste_time_s"]
            for r in rows
            if (r["backend"], r["variant"], r["group"], r["mode"]) == cell
        ]
        means.append(f"{np.mean(values):.0f}")
    return "/".join(means)


def test_physics_survival_names_the_claim_that_does_not_survive():
    rows = synthetic("default", "kinematic") + synthetic("default", "mujoco", reverse=True)
    lines = physics.survival_lines(rows)
    assert len(lines) == 5
    assert lines[0] == (
        f"- **C1** ({claims.CLAIMS['C1']}): reproduced on the twin but not reproduced under "
        "physics: the verdict does NOT survive physics."
    )
    assert lines[1].endswith("inconclusive on both backends.")
    assert physics.survival_lines(synthetic("default", "kinematic")) == []


def test_physics_table_pairs_seeds_and_marks_only_clear_differences():
    twin = synthetic("default", "kinematic")
    real = synthetic("default", "mujoco")
    for r in real:
        r["waste_time_s"] += 40.0  # physics wastes 40 s more, seed by seed
    lines = physics.paired_backend_table(twin + real)
    assert len(lines) == 2 + 2 * 3  # head, rule, 2 groups x 3 modes
    first = [c.strip() for c in lines[2].strip("|").split("|")]
    assert first[:4] == ["1t2r", "heterogeneous", "apf", "10"]  # the paper's mode order
    assert first[4] == "+40.0 [+40.0, +40.0] *"
    assert first[5] == "+0.000 [+0.000, +0.000]"  # equal on every seed: no mark


def test_physics_table_with_one_common_seed_claims_no_difference():
    """One paired seed has no interval (NaN bounds): it must not be marked as excluding 0."""
    twin = [r for r in synthetic("default", "kinematic") if r["seed"] == 0]
    real = [dict(r, backend="mujoco", waste_time_s=r["waste_time_s"] + 40) for r in twin]
    lines = physics.paired_backend_table(twin + real)
    assert all("*" not in line for line in lines[2:]), lines
    assert "| 1 |" in lines[2]


LONG_CHANGES = {
    "default": "",
    "saturation_100": "drive.force_saturation: 1.5 -> 1.0; wander.strength: 1.5 -> 1.0",
    "range_075": "all_adjust.robot_near_target: 0.5 -> 0.75; apf.robot_repulsion_range: 0.5 -> "
    "0.75; apf.target_fade: 0.5 -> 0.75; learning.nearby: 0.5 -> 0.75; sensing_range: 0.5 -> 0.75",
}


def test_map_labels_break_at_word_boundaries_only():
    labels = sensitivity.map_labels(list(LONG_CHANGES), LONG_CHANGES)
    assert labels[0] == "default"
    for label, (variant, change) in zip(labels[1:], list(LONG_CHANGES.items())[1:], strict=True):
        lines = label.splitlines()
        assert 1 <= len(lines) <= sensitivity.LABEL_LINES
        assert all(len(line) <= sensitivity.LABEL_WRAP for line in lines)
        text = " ".join(lines)
        full = f"{variant}: {change}"
        if text.endswith(" ..."):  # cut after the last whole word that fits
            kept = text[: -len(" ...")]
            assert full.startswith(kept) and full[len(kept)] == " ", (kept, full)
        else:
            assert text == full


def test_map_figure_is_sized_to_its_rows_without_blank_margins(tmp_path):
    import matplotlib.image

    rows = synthetic("default", "kinematic") + synthetic("flipped", "kinematic", reverse=True)
    matrix = sensitivity.claims_matrix(rows, "kinematic")
    changes = {"flipped": LONG_CHANGES["range_075"]}
    heights = {}
    for n in (2, 12):
        big = {f"v{k:02d}" if k else "default": matrix["flipped"] for k in range(n)}
        path = tmp_path / f"map{n}.png"
        sensitivity.map_figure(big, {v: changes["flipped"] for v in big}, path, "map")
        image = matplotlib.image.imread(path)[..., :3]
        ink = (image < 0.95).any(axis=2)  # pixels that are not white paper
        filled_rows = np.flatnonzero(ink.any(axis=1))
        filled_cols = np.flatnonzero(ink.any(axis=0))
        dpi = 120  # figures.save's; bbox_inches="tight" leaves 0.1 in of paper round it
        # the drawing reaches every edge of the saved image: no blank band anywhere
        assert filled_rows[0] <= 0.2 * dpi and len(ink) - filled_rows[-1] <= 0.2 * dpi
        assert filled_cols[0] <= 0.2 * dpi and ink.shape[1] - filled_cols[-1] <= 0.2 * dpi
        # nor inside it: no empty band taller than half an inch between title, map, footnote
        assert np.diff(filled_rows).max() <= 0.5 * dpi, np.diff(filled_rows).max()
        heights[n] = len(ink)
    assert heights[12] > 3 * heights[2]  # the height follows the number of rows


def test_the_ratio_curve_takes_two_variants_of_one_ratio(tmp_path):
    """Two variants may share a decrease ratio and rule (e.g. the default and a variant that
    changes something else): the curve sorts them by ratio, never by their intervals."""
    from museum_mj.lab.sensitivity import all_adjust_curve

    manifest, rows = {}, []
    for i, (name, ratio) in enumerate((("a", 0.5), ("b", 0.8), ("c", 0.8), ("d", 0.95))):
        aa = {"rule": "per-encounter", "decrease_ratio": ratio}
        manifest[f"fp{i}"] = {"variant": name, "scenario": "1t2r", "group": "homogeneous",
                              "resolved": {"all_adjust": aa}}  # fmt: skip
        for group in ("homogeneous", "heterogeneous"):
            base = {"backend": "kinematic", "scenario": "1t2r", "variant": name, "group": group}
            rows += [
                {**base, "mode": "all-adjust", "waste_time_s": 100.0 * i + s} for s in range(3)
            ]
    changes = {v: "all_adjust.decrease_ratio" for v in "abcd"}
    assert all_adjust_curve(rows, manifest, changes, "kinematic", tmp_path / "curve.png")
    assert (tmp_path / "curve.png").stat().st_size > 0
