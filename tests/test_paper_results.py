"""The committed paper grid still reproduces: experiments/results/paper/results.jsonl.

Three kinematic rows of different modes and configurations (a fixed choice) are rerun with
the command the report prints,

    python -m museum_mj.run --mode M --scenario S --group G --backend kinematic
        --engine E --steps 20000 --seed N --json --out DIR

and must match the committed row exactly, on `--engine reference` and on `--engine compiled`
(the rows were made by the compiled engine; the reference engine must still give them, bit
for bit). Their fingerprint must also be that of today's preset: when it is not, the
defaults changed since the results were committed and the paper grid must be rerun (`python
-m museum_mj.sweep experiments/paper.toml`). A missing results file fails; it never skips.
About 10 s per reference rerun on one core, 2 s compiled.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from museum_mj import Scenario
from museum_mj.lab.grid import fingerprint
from museum_mj.lab.store import read_rows

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "experiments" / "results" / "paper" / "results.jsonl"
STEPS = 20000
# (scenario, group, mode, seed). Seed 2 of the homogeneous learner decided state (1, 1)
# with different weights in the committed results, so weight_difference_11 is a number.
CHOSEN = [
    ("1t2r", "homogeneous", "learning", 2),
    ("1t2r", "heterogeneous", "all-adjust", 1),
    ("3t3r", "homogeneous", "apf", 2),
]
EXACT = ("waste_steps", "mean_targets_observed", "mean_free_robots", "mean_unneeded_robots")
LEARNER = ("weight_difference_11", "draw_11", "learned_weights")


def committed(scenario: str, group: str, mode: str, seed: int) -> dict:
    assert RESULTS.is_file(), f"{RESULTS} is missing: the paper grid's results must be committed"
    rows, _ = read_rows(RESULTS)
    found = [
        r
        for r in rows
        if (r["scenario"], r["group"], r["mode"], r["seed"], r["backend"])
        == (scenario, group, mode, seed, "kinematic")
        and r.get("variant", "default") == "default"
    ]
    assert len(found) == 1, f"{RESULTS}: {len(found)} rows of {scenario} {group} {mode} {seed}"
    row = found[0]
    assert row["steps"] == STEPS and row["grid"] == "paper", row
    return row


def test_results_hold_every_configuration_of_the_paper_grid():
    assert RESULTS.is_file(), f"{RESULTS} is missing: the paper grid's results must be committed"
    rows, _ = read_rows(RESULTS)
    kinematic = {
        (r["scenario"], r["group"], r["mode"], r["seed"])
        for r in rows
        if r["backend"] == "kinematic"
    }
    assert len(kinematic) == 2 * 2 * 3 * 100, len(kinematic)


@pytest.mark.parametrize(("scenario", "group", "mode", "seed"), CHOSEN)
def test_committed_rows_have_todays_fingerprint(scenario, group, mode, seed):
    row = committed(scenario, group, mode, seed)
    today = fingerprint(replace(Scenario.preset(scenario, group), steps=STEPS))
    assert row["fingerprint"] == today, (
        f"{scenario} {group}: the committed results were made under configuration "
        f"{row['fingerprint']}, today's defaults give {today}: rerun experiments/paper.toml"
    )


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["reference", "compiled"])
@pytest.mark.parametrize(("scenario", "group", "mode", "seed"), CHOSEN)
def test_rerun_reproduces_the_committed_row(scenario, group, mode, seed, engine, tmp_path):
    row = committed(scenario, group, mode, seed)
    command = (
        f"--mode {mode} --scenario {scenario} --group {group} --backend kinematic "
        f"--steps {STEPS} --seed {seed} --engine {engine} --json --out {tmp_path / 'out'}"
    ).split()
    result = subprocess.run(
        [sys.executable, "-m", "museum_mj.run", *command],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    rerun = json.loads(result.stdout.strip().splitlines()[-1])
    same = ("mode", "backend", "scenario", "group", "seed", "steps")
    assert {k: rerun[k] for k in same} == {k: row[k] for k in same}
    assert rerun["engine"] == engine
    keys = EXACT + (LEARNER if mode == "learning" else ())
    got = {k: rerun.get(k) for k in keys}
    want = {k: row.get(k) for k in keys}
    assert got == want  # exactly: the same seed runs the same episode bit for bit
    if mode == "learning":
        assert isinstance(row["weight_difference_11"], float), row["weight_difference_11"]
