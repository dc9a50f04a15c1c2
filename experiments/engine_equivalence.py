"""The compiled engine against the reference on the same episodes: exact, then statistical.

    python experiments/engine_equivalence.py REFERENCE_FOLDER COMPILED_FOLDER [--out FILE]

Pairs the rows of two sweep folders of the same grid by (fingerprint, mode, backend, seed,
steps), one folder run with `--engine reference` (every committed folder is), the other
with `--engine compiled`. It reports:

- how many pairs agree in every field but `engine` and `version` (bit for bit: the numbers
  are compared as the JSON floats they are);
- per (scenario, group, mode, backend) cell, the seed-paired mean difference compiled minus
  reference of waste time, targets observed, free robots and (learning) draws in state
  (1, 1), with its 95 % interval (`museum_mj.lab.stats`), and whether the interval contains
  0 and is narrower than the paper's smallest gap between the values it compares.

With `--grid GRID.toml` (the grid both folders were swept from), every pair that differs is
rerun today on the reference engine: if today's reference equals the compiled row, the
reference folder's row is stale (made by older code under the same fingerprint) and the
compiled engine is not at fault; if it equals the old row, the compiled engine is.

Exit 1 when a pair differs in a field (and, with --grid, today's reference does not clear
the compiled engine) or an interval fails either test.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

from museum_mj.atomic import write_atomic
from museum_mj.lab import stats
from museum_mj.lab.store import read_rows

IGNORED = {"engine", "version"}  # what may differ between the two folders' rows
# The paper's smallest gap between the values each metric compares (its Figures 3-7): free
# robots 0.10 / 0.15 / 0.26, targets observed 2.66 / 2.68 / 2.59, draws 24 % / 15 %; waste
# time is compared only as an ordering, so its gap is that of the closest committed means.
PAPER_GAP = {"mean_free_robots": 0.05, "mean_targets_observed": 0.02, "draw_11": 0.09,
             "waste_time_s": None}  # fmt: skip


def key(row: dict[str, Any]) -> tuple:
    return (row["fingerprint"], row["mode"], row["backend"], row["seed"], row["steps"])


def value(row: dict[str, Any], metric: str) -> float | None:
    v = row.get(metric)
    if metric == "draw_11":
        return None if v is None else float(bool(v))
    return None if v is None else float(v)


def compare(reference: list[dict], compiled: list[dict]) -> dict[str, Any]:
    want = {key(r): r for r in reference}
    got = {key(r): r for r in compiled}
    paired = sorted(set(want) & set(got))
    differing = [
        {"row": list(k), "fields": sorted(f for f in set(want[k]) | set(got[k])
                                          if f not in IGNORED and want[k].get(f) != got[k].get(f))}
        for k in paired
    ]  # fmt: skip
    differing = [d for d in differing if d["fields"]]
    cells: dict[tuple, list[tuple]] = defaultdict(list)
    for k in paired:
        r = want[k]
        cells[(r["scenario"], r["group"], r["mode"], r["backend"])].append(k)
    out_cells = []
    for cell, keys in sorted(cells.items()):
        metrics = {}
        for metric, gap in PAPER_GAP.items():
            a = {k[3]: value(got[k], metric) for k in keys}
            b = {k[3]: value(want[k], metric) for k in keys}
            seeds = [s for s in a if a[s] is not None and b[s] is not None]
            if len(seeds) < 2:
                continue
            d = stats.paired_difference({s: a[s] for s in seeds}, {s: b[s] for s in seeds})
            width = d.high - d.low
            metrics[metric] = {
                "n": d.n, "mean_difference": d.estimate, "low": d.low, "high": d.high,
                "contains_0": d.low <= 0.0 <= d.high,
                "narrower_than_paper_gap": None if gap is None else width < gap,
            }  # fmt: skip
        out_cells.append({"cell": list(cell), "pairs": len(keys), "metrics": metrics})
    return {
        "reference_rows": len(reference),
        "compiled_rows": len(compiled),
        "pairs": len(paired),
        "pairs_equal_in_every_field": len(paired) - len(differing),
        "all_differing": differing,
        "cells": out_cells,
    }


def rerun_differing(report: dict[str, Any], grid_file: Path, compiled: list[dict]) -> None:
    """Rerun each differing pair on today's reference engine; adds "reference_today" to each
    ("equals compiled" or "equals the old row" or "equals neither") and counts them."""
    from museum_mj.episode import run_episodes
    from museum_mj.lab.grid import configurations, load_grid

    grid = load_grid(grid_file)
    by_row = {key(r): r for r in compiled}
    batches: dict[tuple, list[dict]] = defaultdict(list)  # one batch per configuration cell
    for d in report["all_differing"]:
        fp, mode, backend, _, steps = d["row"]
        batches[(fp, mode, backend, steps)].append(d)
    verdicts: dict[str, int] = defaultdict(int)
    for (fp, mode, backend, steps), diffs in batches.items():
        sc = next(c for c in configurations(grid, steps) if c.fingerprint == fp).scenario
        seeds = [d["row"][3] for d in diffs]
        results = run_episodes(sc, mode, backend, seeds, steps, engine="reference")
        for d, result in zip(diffs, results, strict=True):
            today, row = result.summary(), by_row[tuple(d["row"])]
            same = all(today.get(f) == row.get(f) for f in d["fields"])
            d["reference_today"] = "equals compiled" if same else "differs from compiled"
            verdicts[d["reference_today"]] += 1
    report["reference_today"] = dict(verdicts)


def passed(report: dict[str, Any]) -> bool:
    cleared = report.get("reference_today", {}).get("equals compiled", 0)
    ok = len(report["all_differing"]) == cleared and report["pairs"] > 0
    for cell in report["cells"]:
        for m in cell["metrics"].values():
            ok &= m["contains_0"] and m["narrower_than_paper_gap"] is not False
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reference", type=Path, help="a folder swept with --engine reference")
    parser.add_argument("compiled", type=Path, help="the same grid swept with --engine compiled")
    parser.add_argument("--grid", type=Path, help="rerun differing pairs on today's reference")
    parser.add_argument("--out", type=Path, help="also write the report here, as JSON")
    args = parser.parse_args(argv)
    reference, _ = read_rows(args.reference / "results.jsonl")
    compiled, _ = read_rows(args.compiled / "results.jsonl")
    report = compare(list(reference), list(compiled))
    if args.grid and report["all_differing"]:
        rerun_differing(report, args.grid, list(compiled))
    ok = passed(report)
    print(f"{report['pairs']} pairs, {report['pairs_equal_in_every_field']} equal in every "
          f"field but {sorted(IGNORED)}")  # fmt: skip
    if "reference_today" in report:
        print(f"differing pairs rerun on today's reference engine: {report['reference_today']}")
    for cell in report["cells"]:
        parts = [f"{m} {v['mean_difference']:+.2g} [{v['low']:+.2g}, {v['high']:+.2g}]"
                 for m, v in cell["metrics"].items()]  # fmt: skip
        print(f"  {' '.join(cell['cell'])} (n={cell['pairs']}): " + "; ".join(parts))
    print("equivalent" if ok else "NOT equivalent")
    if args.out:
        write_atomic(args.out, json.dumps(report, indent=1) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
