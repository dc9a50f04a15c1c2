"""Tables, figures and REPORT.md from a sweep's results.jsonl.

Figures: `waste_time.png` (the paper's Figure 3: mean waste time per configuration, both
backends), `weight_difference.png` (Figures 4 and 5: distribution of robot 0's minus robot 1's
learned weight in state (1, 1), 1 target + 2 robots; in a heterogeneous group robot 0 is the
fast one), `cooperation_3t3r.png` (targets observed and free robots, 3 targets + 3 robots).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from museum_mj.control.weighting import MODES
from museum_mj.lab.store import read_jsonl, write_atomic
from museum_mj.sim.scenario import GROUPS

Key = tuple[str, str, str, str]


def group_rows(rows: list[dict[str, Any]]) -> dict[Key, list[dict[str, Any]]]:
    groups: dict[Key, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["scenario"], r["group"], r["mode"], r["backend"])].append(r)
    return groups


def mean_sem(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    sem = float(a.std(ddof=1) / np.sqrt(len(a))) if len(a) > 1 else float("nan")
    return float(a.mean()), sem


def summarise(groups: dict[Key, list[dict[str, Any]]]) -> list[dict[str, Any]]:
    table = []
    for key in sorted(groups):
        rows = groups[key]
        waste, waste_sem = mean_sem([r["waste_time_s"] for r in rows])
        diffs = [r["weight_difference_11"] for r in rows if r["weight_difference_11"] is not None]
        table.append(
            {
                "scenario": key[0],
                "group": key[1],
                "mode": key[2],
                "backend": key[3],
                "episodes": len(rows),
                "steps": rows[0]["steps"],
                "waste_time_s": waste,
                "waste_time_sem": waste_sem,
                "waste_fraction": float(np.mean([r["waste_steps"] / r["steps"] for r in rows])),
                "targets_observed": mean_sem([r["mean_targets_observed"] for r in rows])[0],
                "free_robots": mean_sem([r["mean_free_robots"] for r in rows])[0],
                "draw_rate": float(np.mean([d == 0 for d in diffs])) if diffs else None,
                "decided_11": len(diffs),
            }
        )
    return table


def _markdown_table(table: list[dict[str, Any]]) -> str:
    head = (
        "| scenario | group | mode | backend | episodes | waste time [s] | waste % | "
        "targets observed | free robots | (1,1) draws |"
    )
    lines = [head, "|" + "---|" * 10]
    for t in table:
        draws = (
            "" if t["draw_rate"] is None else f"{100 * t['draw_rate']:.0f} % of {t['decided_11']}"
        )
        lines.append(
            f"| {t['scenario']} | {t['group']} | {t['mode']} | {t['backend']} | {t['episodes']} | "
            f"{t['waste_time_s']:.1f} ± {t['waste_time_sem']:.1f} | "
            f"{100 * t['waste_fraction']:.1f} | "
            f"{t['targets_observed']:.2f} | {t['free_robots']:.2f} | {draws} |"
        )
    return "\n".join(lines)


def _claims(table: list[dict[str, Any]]) -> list[str]:
    """The paper's central claim per (group, backend): all-adjust and learning waste less
    than APF in 1 target + 2 robots."""
    by = {(t["scenario"], t["group"], t["mode"], t["backend"]): t for t in table}
    lines = []
    for backend in sorted({t["backend"] for t in table}):
        for group in GROUPS:
            cells = [by.get(("1t2r", group, m, backend)) for m in MODES]
            if any(c is None for c in cells):
                continue
            apf, adjust, learn = (c["waste_time_s"] for c in cells)
            holds = adjust < apf and learn < apf
            lines.append(
                f"- {backend}, {group}: APF {apf:.1f} s, all-adjust {adjust:.1f} s, learning "
                f"{learn:.1f} s -> {'holds' if holds else 'does NOT hold'}"
                f"; learning {'beats' if learn < adjust else 'does not beat'} all-adjust"
            )
    return lines


def plot(
    table: list[dict[str, Any]], groups: dict[Key, list[dict[str, Any]]], out: Path
) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    backends = sorted({t["backend"] for t in table})
    by = {(t["scenario"], t["group"], t["mode"], t["backend"]): t for t in table}
    scenarios = sorted({t["scenario"] for t in table})
    fig, axes = plt.subplots(1, len(scenarios), figsize=(6 * len(scenarios), 4), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        labels = [f"{g[:6]}.\n{b}" for g in GROUPS for b in backends]
        x = np.arange(len(labels))
        for i, mode in enumerate(MODES):
            cells = [by.get((scenario, g, mode, b)) for g in GROUPS for b in backends]
            means = [c["waste_time_s"] if c else np.nan for c in cells]
            sems = [c["waste_time_sem"] if c else 0 for c in cells]
            ax.bar(x + (i - 1) * 0.27, means, 0.27, yerr=sems, label=mode, capsize=2)
        ax.set_xticks(x, labels)
        ax.set_ylabel("waste time [s]")
        ax.set_title(f"Waste time, {scenario}")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "waste_time.png", dpi=120)
    plt.close(fig)
    written.append("waste_time.png")

    fig, axes = plt.subplots(1, len(GROUPS), figsize=(10, 3.6), squeeze=False)
    bins = np.arange(-1.25, 1.5, 0.5)
    for ax, group in zip(axes[0], GROUPS, strict=True):
        for backend in backends:
            diffs = [
                r["weight_difference_11"]
                for r in groups.get(("1t2r", group, "learning", backend), [])
                if r["weight_difference_11"] is not None
            ]
            if diffs:
                ax.hist(
                    diffs,
                    bins=bins,
                    weights=np.full(len(diffs), 1 / len(diffs)),
                    histtype="step",
                    linewidth=2,
                    label=f"{backend} (n={len(diffs)})",
                )
        ax.set_xlabel("learned weight, robot 0 - robot 1, state (1, 1)")
        ax.set_ylabel("probability")
        ax.set_title(group)
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
    fig.tight_layout()
    fig.savefig(out / "weight_difference.png", dpi=120)
    plt.close(fig)
    written.append("weight_difference.png")
    return written


def plot_trace(weight_trace: np.ndarray, control_dt: float, title: str, path: Path) -> None:
    """Each robot's attraction weight over an episode, (steps, R), as a figure at `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps, n_robots = weight_trace.shape
    time = np.arange(steps) * control_dt
    fig, axes = plt.subplots(
        n_robots, 1, figsize=(7, 1.2 + 1.1 * n_robots), sharex=True, squeeze=False
    )
    for r, ax in enumerate(axes[:, 0]):
        ax.plot(
            time,
            weight_trace[:, r],
            drawstyle="steps-post",
            linewidth=0.8,
            color=f"C{r}",
            label=f"robot {r}",
        )
        ax.set_ylabel("weight")
        ax.legend(loc="upper right")
    ax = axes[-1, 0]
    ax.set_xlabel("time [s]")
    axes[0, 0].set_title(f"attraction weight over time: {title}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(out: Path) -> Path:
    """Write OUT/summary.json, the figures and OUT/REPORT.md; returns the report's path."""
    import json

    rows = read_jsonl(out / "results.jsonl")
    if not rows:
        raise FileNotFoundError(f"no results in {out / 'results.jsonl'}")
    groups = group_rows(rows)
    table = summarise(groups)
    figures = plot(table, groups, out)
    write_atomic(out / "summary.json", json.dumps(table, indent=2))
    text = "\n".join(
        [
            f"# museum_mj sweep report ({out})",
            "",
            "Generated by `python -m museum_mj.report` from results.jsonl; means ± standard error "
            "over episodes. Waste time: seconds with two or more robots observing one target.",
            "",
            "## The paper's central claim (1 target + 2 robots)",
            "",
            *_claims(table),
            "",
            "## All configurations",
            "",
            _markdown_table(table),
            "",
            "## Figures",
            "",
            *[f"![{f}]({f})" for f in figures],
            "",
        ]
    )
    path = out / "REPORT.md"
    write_atomic(path, text)
    return path


def main(argv: list[str] | None = None) -> int:
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m museum_mj.report RESULTS_DIR", file=sys.stderr)
        return 2
    try:
        print(write_report(Path(args[0])))
    except FileNotFoundError as err:
        print(f"museum_mj.report: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
