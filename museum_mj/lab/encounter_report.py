"""The encounter experiment's report: hazard matrices, the mixed/equal ratio, who leaves, and
what the toy model of the learner predicts from them.

Per configuration (reading, group, backend), from the rows of `museum_mj.lab.encounters`:

- **exit hazard** per cell (w1, w2): exits per 1000 joint steps together, the exponential
  MLE with censoring at the cap (`museum_mj.lab.hazards.cell_hazards`), and the
  cause-specific hazards of the two competing events over the same exposure: one robot
  losing only the target ("target only": the robots still sense each other) and the robots
  losing each other ("mutual");
- **the mixed/equal ratio** (`hazards.mixed_equal_ratio`, delta method), of the exits and of
  the mutual losses. The toy model (`museum_mj.lab.toy`; experiments/README) needs a ratio of
  about 2 or more of *mutual* losses for the paper's draw rates: an exit by one robot losing
  only the target costs that robot's action -0.51 and moves nothing towards a difference;
- **who leaves**: in mixed cells the share of exits whose leaver had the lower weight; in
  the heterogeneous group the share whose leaver was the fast robot (robot 0);
- **the toy's prediction** from the exit matrix and those shares (`toy.predict`, 4000 pairs
  x 20000 steps, seed 0), with `gap_steps` the learner's mean gap between encounters; only
  when the grid's weights are the learner's actions.

Outputs (atomically): REPORT.md, summary.csv (one row per configuration and cell),
summary.json (per configuration), hazards_<backend>.png (heatmaps), ratios.png.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.lab import hazards
from museum_mj.lab.encounters import EncounterGrid, read_encounter_rows
from museum_mj.lab.figures import _pyplot, save
from museum_mj.lab.separation import leaver_rank
from museum_mj.lab.stats import Interval, rate_difference, wilson
from museum_mj.lab.store import inside
from museum_mj.lab.toy import predict
from museum_mj.sim import backend_table
from museum_mj.sim.params import LearningParams

THRESHOLD = 2.0  # the mixed/equal ratio of mutual losses the paper's draw rates need (toy)
GAP_STEPS = 1250.0  # the learner's mean gap between encounters, joint steps (1011-1504 measured)
TOY_EPISODES = 4000
Config = tuple[str, str, str]  # (reading, group, backend)


def _cells(rows: list[dict[str, Any]], event: str) -> dict[hazards.Cell, tuple[list, list]]:
    """{(w1, w2): (times, observed)} of one event: "exit", "target only" or "mutual"."""
    out: dict[hazards.Cell, tuple[list, list]] = defaultdict(lambda: ([], []))
    for r in rows:
        seen = {
            "exit": r["target_observed"] or r["robots_observed"],
            "target only": r["target_observed"] and not r["robots_observed"],
            "mutual": r["robots_observed"],
        }[event]
        out[(r["w1"], r["w2"])][0].append(r["time"])
        out[(r["w1"], r["w2"])][1].append(seen)
    return dict(sorted(out.items()))


def _ratio(cells: dict[hazards.Cell, tuple[list, list]]) -> Interval | None:
    try:
        return hazards.mixed_equal_ratio(cells, "delta")
    except ValueError:  # no events on one side
        return None


def _leaver(r: dict[str, Any]) -> int:
    return r["robots_leaver"] if r["robots_observed"] else r["target_leaver"]


def analyse(rows: list[dict[str, Any]], weights: tuple[float, ...],
            gap_steps: float = GAP_STEPS) -> dict[str, Any]:  # fmt: skip
    """One configuration's figures (the module docstring); rows of one (reading, group,
    backend)."""
    exit_cells = _cells(rows, "exit")
    rates = {e: hazards.cell_hazards(_cells(rows, e)) for e in ("exit", "target only", "mutual")}
    index = {w: i for i, w in enumerate(weights)}
    matrix = {e: np.full((len(weights),) * 2, math.nan) for e in rates}
    for e, by_cell in rates.items():
        for (w1, w2), h in by_cell.items():
            matrix[e][index[w1], index[w2]] = h.rate.estimate
    exits = [r for r in rows if r["target_observed"] or r["robots_observed"]]
    mutual = [r for r in exits if r["robots_observed"]]
    mixed = [r for r in exits if r["w1"] != r["w2"]]
    ranks = leaver_rank(np.array([_leaver(r) for r in mixed], dtype=int),
                        np.array([(r["w1"], r["w2"]) for r in mixed]).reshape(-1, 2))  # fmt: skip
    decided = ranks[np.isin(ranks, ("low", "high"))]
    single = [r for r in exits if _leaver(r) in (0, 1)]
    fast = rows[0].get("fast_robot") if rows else None
    shares = {
        "target_only": 1 - len(mutual) / len(exits) if exits else math.nan,
        "leaver_loses_target": (
            sum(r["target_observed"] for r in mutual) / len(mutual) if mutual else 0.5
        ),  # fmt: skip
        "low_leaves": float(np.mean(decided == "low")) if len(decided) else 0.5,
        "fast_leaves": (
            float(np.mean([_leaver(r) == fast for r in single]))
            if fast is not None and single
            else math.nan
        ),  # fmt: skip
    }
    toy = (
        None
        if tuple(weights) != tuple(LearningParams().actions)
        else predict(
            np.nan_to_num(matrix["exit"]),
            TOY_EPISODES,
            20000,
            0,
            gap_steps=gap_steps,
            leaver_loses_target=shares["leaver_loses_target"],
            low_leaves=shares["low_leaves"],
            target_only=0.0 if math.isnan(shares["target_only"]) else shares["target_only"],
        )
    )
    return {
        "n": len(rows),
        "exits": len(exits),
        "rates": rates,
        "matrix": matrix,
        "ratio_exit": _ratio(exit_cells),
        "ratio_mutual": _ratio(_cells(rows, "mutual")),
        "shares": shares,
        "toy": toy,
    }


def group_rows(rows: list[dict[str, Any]]) -> dict[Config, list[dict[str, Any]]]:
    out: dict[Config, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        out[(r["reading"], r["group"], r["backend"])].append(r)
    return out


def _order(grid: EncounterGrid, configs: list[Config]) -> list[Config]:
    rank = {r.name: i for i, r in enumerate(grid.readings)}
    twin = backend_table.twin()
    return sorted(configs, key=lambda c: (c[2] != twin, c[2], rank.get(c[0], 1e9),
                                          c[1] != "homogeneous"))  # fmt: skip


def _text(x: Interval | None, digits: int = 2) -> str:
    if x is None:
        return "n/a (no events on one side)"
    return f"{x.estimate:.{digits}f} [{x.low:.{digits}f}, {x.high:.{digits}f}]"


def summary_rows(results: dict[Config, dict[str, Any]]) -> list[dict[str, Any]]:
    """summary.csv: one row per configuration and cell."""
    out = []
    for (reading, group, backend), a in results.items():
        for cell, h in a["rates"]["exit"].items():
            to, mu = a["rates"]["target only"][cell], a["rates"]["mutual"][cell]
            out.append({
                "reading": reading, "group": group, "backend": backend,
                "w1": cell[0], "w2": cell[1], "n": h.n, "exits": h.events,
                "target_only": to.events, "mutual": mu.events, "exposure_steps": h.exposure,
                "exit_per_1000": h.rate.estimate, "exit_low": h.rate.low,
                "exit_high": h.rate.high, "target_only_per_1000": to.rate.estimate,
                "mutual_per_1000": mu.rate.estimate, "mutual_low": mu.rate.low,
                "mutual_high": mu.rate.high, "median_steps": h.median.estimate,
            })  # fmt: skip
    return out


def _interval_json(x: Interval | None) -> dict[str, float] | None:
    return None if x is None else {"estimate": x.estimate, "low": x.low, "high": x.high}


def summary_json(results: dict[Config, dict[str, Any]], weights: tuple[float, ...]) -> list:
    return [
        {
            "reading": reading,
            "group": group,
            "backend": backend,
            "n": a["n"],
            "exits": a["exits"],
            "weights": list(weights),
            "exit_per_1000": a["matrix"]["exit"].tolist(),
            "target_only_per_1000": a["matrix"]["target only"].tolist(),
            "mutual_per_1000": a["matrix"]["mutual"].tolist(),
            "ratio_exit": _interval_json(a["ratio_exit"]),
            "ratio_mutual": _interval_json(a["ratio_mutual"]),
            "shares": a["shares"],
            "toy": None if a["toy"] is None else a["toy"].to_json(),
        }  # fmt: skip
        for (reading, group, backend), a in results.items()
    ]


def hazard_figure(results: dict[Config, dict[str, Any]], weights: tuple[float, ...],
                  backend: str, path: Path) -> None:  # fmt: skip
    """Exit hazard matrices as heatmaps: one row per reading, one column per group."""
    plt = _pyplot()
    mine = {c: a for c, a in results.items() if c[2] == backend}
    readings = list(dict.fromkeys(c[0] for c in mine))
    groups = ["homogeneous", "heterogeneous"]
    top = max(float(np.nanmax(a["matrix"]["exit"])) for a in mine.values())
    fig, axes = plt.subplots(len(readings), 2, figsize=(6.2, 2.6 * len(readings)),
                             squeeze=False, constrained_layout=True)  # fmt: skip
    labels = [f"{w:g}" for w in weights]
    image = None
    for i, reading in enumerate(readings):
        for j, group in enumerate(groups):
            ax = axes[i, j]
            a = mine.get((reading, group, backend))
            ax.set_xticks(range(len(weights)), labels)
            ax.set_yticks(range(len(weights)), labels)
            if a is None:
                ax.set_axis_off()
                continue
            m = a["matrix"]["exit"]
            image = ax.imshow(m, cmap="viridis", vmin=0, vmax=top, origin="lower")
            for (y, x), v in np.ndenumerate(m):
                ax.text(x, y, f"{v:.2g}", ha="center", va="center", fontsize=7,
                        color="white" if v < top / 2 else "black")  # fmt: skip
            ax.set_title(f"{reading}, {group}", fontsize=8)
            ax.set_xlabel("w2 (robot 1)", fontsize=7)
            ax.set_ylabel("w1 (robot 0)", fontsize=7)
    if image is not None:
        fig.colorbar(image, ax=axes, shrink=0.5, label="exits per 1000 joint steps")
    fig.suptitle(f"Exit hazard of a pair on one target ({backend})", fontsize=10)
    save(fig, path)


def ratio_figure(results: dict[Config, dict[str, Any]], path: Path) -> None:
    """The mixed/equal ratio per configuration, exits and mutual losses, threshold marked."""
    plt = _pyplot()
    configs = list(results)
    fig, ax = plt.subplots(figsize=(7, 0.32 * len(configs) + 1.5))
    kinds = (("ratio_exit", "tab:blue", "all exits"), ("ratio_mutual", "tab:red", "mutual losses"))
    for k, (key, colour, label) in enumerate(kinds):
        shown = [(y, results[c][key]) for y, c in enumerate(configs)]
        shown = [(y, r) for y, r in shown if r is not None and math.isfinite(r.high)]
        for i, (y, r) in enumerate(shown):
            ax.errorbar(
                r.estimate,
                y + (k - 0.5) * 0.3,
                xerr=[[r.estimate - r.low], [r.high - r.estimate]],
                fmt="o",
                color=colour,
                ms=3,
                label=label if i == 0 else None,
            )
    ax.axvline(1.0, color="grey", lw=0.8)
    ax.axvline(
        THRESHOLD, color="black", ls="--", lw=1, label=f"needed for the paper ({THRESHOLD:g})"
    )
    ax.set_yticks(range(len(configs)), [" ".join(c) for c in configs], fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("mixed / equal hazard (95 % interval)")
    ax.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3, frameon=False)
    ax.invert_yaxis()
    save(fig, path)


def learner_draws(folder: Path) -> dict[Config, tuple[int, int]]:
    """(draws, decided episodes) of the learner on 1t2r per (variant, group, backend) of a
    sweep's results folder (`python -m museum_mj.sweep`), for the toy's validation."""
    from museum_mj.lab.store import read_rows

    out: dict[Config, list[int]] = defaultdict(lambda: [0, 0])
    for r in read_rows(folder / "results.jsonl")[0]:
        if r["mode"] == "learning" and r["scenario"] == "1t2r" and r.get("draw_11") is not None:
            k = out[(r.get("variant", "default"), r["group"], r["backend"])]
            k[0] += bool(r["draw_11"])
            k[1] += 1
    return {c: (k, n) for c, (k, n) in out.items()}


def validation_lines(results: dict[Config, dict[str, Any]],
                     learner: dict[Config, tuple[int, int]], where: str) -> list[str]:  # fmt: skip
    """The toy's draw rate beside the full learner's where both ran (same reading name)."""
    lines = [
        f"## The toy against the full learner ({where})",
        "",
        "The toy's draws from this folder's exit matrix and shares, beside the concurrent "
        "learner's draws in (1, 1) over the decided 1t2r learning episodes of the sweep with "
        "the same reading (variant) name, and their difference (Newcombe 95 % interval).",
        "",
        "| reading | group | backend | learner draws | toy draws | learner − toy |",
        "|---|---|---|---|---|---|",
    ]
    for config, a in results.items():
        if config not in learner or a["toy"] is None:
            continue
        k, n = learner[config]
        toy = a["toy"].draw_rate
        d = rate_difference(k, n, round(toy.estimate * toy.n), toy.n)
        lines.append(
            f"| {' | '.join(config)} | {wilson(k, n).text(3)} of {n} | {toy.text(3)} | "
            f"{d.estimate:+.3f} [{d.low:+.3f}, {d.high:+.3f}] |"
        )
    return [*lines, ""]


def write_report(folder: Path, grid: EncounterGrid, gap_steps: float = GAP_STEPS,
                 learner: Path | None = None) -> None:  # fmt: skip
    """REPORT.md, summary.csv, summary.json and the figures of a folder's rows; with
    `learner` (a sweep's results folder) the toy's validation against the learner."""
    rows = read_encounter_rows(folder / "results.jsonl")
    grouped = group_rows(rows)
    results = {c: analyse(grouped[c], grid.weights, gap_steps) for c in _order(grid, list(grouped))}
    table = summary_rows(results)
    text = io.StringIO()
    if table:
        w = csv.DictWriter(text, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    write_atomic(inside(folder, folder / "summary.csv"), text.getvalue())
    write_atomic(inside(folder, folder / "summary.json"),
                 json.dumps(summary_json(results, grid.weights), indent=1) + "\n")  # fmt: skip
    for backend in sorted({c[2] for c in results}):
        hazard_figure(
            results, grid.weights, backend, inside(folder, folder / f"hazards_{backend}.png")
        )
    if results:
        ratio_figure(results, inside(folder, folder / "ratios.png"))
    text = report_markdown(results, grid, gap_steps)
    if learner is not None:
        text += "\n".join(validation_lines(results, learner_draws(learner), str(learner)))
    write_atomic(inside(folder, folder / "REPORT.md"), text)


def report_markdown(results: dict[Config, dict[str, Any]], grid: EncounterGrid,
                    gap_steps: float) -> str:  # fmt: skip
    """REPORT.md's text."""
    lines = [
        f"# Encounters: how a pair on one target comes apart ({grid.name})",
        "",
        f"Made by `python -m museum_mj.encounters experiments/{grid.name}.toml`: two robots "
        f"with fixed weights (w1, w2) in {{{', '.join(f'{w:g}' for w in grid.weights)}}}², "
        f"both inside the sensing range of one moving target (within {grid.start_reach:g} of "
        f"it), {grid.encounters} encounters per cell, until the pair exits state (1, 1) or "
        f"{grid.cap} control steps (`museum_mj.lab.encounters`). Hazards are exits per 1000 "
        "joint steps together, censored at the cap (exponential MLE, likelihood-ratio 95 % "
        "intervals); ratios are the mean hazard of the mixed cells (w1 ≠ w2) over the equal "
        "ones (delta method). *Target only*: one robot lost the target while the two still "
        "sensed each other; *mutual*: the robots lost each other.",
        "",
        f"The toy model of the learner in (1, 1) (`museum_mj.lab.toy`, {TOY_EPISODES} pairs × "
        f"20000 steps, {gap_steps:g} steps between encounters) reads the exit matrix and the "
        f"shares below. The paper's draws (24 %, 15 %) need a mixed/equal ratio of mutual "
        f"losses of about {THRESHOLD:g} or more; exits by one robot losing only the target "
        "cost that robot's action and make no difference.",
        "",
        "| reading | group | backend | exits / n | mixed/equal, exits | mixed/equal, mutual "
        "| target only | low weight leaves | fast leaves | toy draws |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (reading, group, backend), a in results.items():
        s = a["shares"]
        fast = "" if math.isnan(s["fast_leaves"]) else f"{s['fast_leaves']:.0%}"
        mark = " **≥ 2**" if a["ratio_mutual"] and a["ratio_mutual"].low >= THRESHOLD else ""
        lines.append(
            f"| {reading} | {group} | {backend} | {a['exits']} / {a['n']} | "
            f"{_text(a['ratio_exit'])} | {_text(a['ratio_mutual'])}{mark} | "
            f"{s['target_only']:.0%} | {s['low_leaves']:.0%} | {fast} | "
            f"{'n/a' if a['toy'] is None else a['toy'].draw_rate.text(3)} |"
        )
    lines += ["", "![mixed/equal ratios](ratios.png)", ""]
    for backend in sorted({c[2] for c in results}):
        lines += [f"![exit hazards, {backend}](hazards_{backend}.png)", ""]
    lines += ["Per cell: summary.csv; per configuration with the matrices: summary.json.", ""]
    return "\n".join(lines)
