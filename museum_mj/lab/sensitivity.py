"""The sensitivity map: every claim of the paper under every variant of a grid.

A sensitivity grid (`experiments/sensitivity.toml`) varies one open choice at a time around
the default reading. For each backend this module takes the five claims' verdicts under
every variant (the report's, judged once by `museum_mj.lab.report.judge`; else judged here
by `museum_mj.lab.claims`), and draws:

- `sensitivity_map_<backend>.png`: variants x claims, each cell coloured by its verdict and
  labelled with its key figures;
- `all_adjust_ratio.png`: all-adjust's waste time against the decrease ratio, one line per
  all-adjust rule, learning's waste under the default reading as a reference.
"""

from __future__ import annotations

import textwrap
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from museum_mj import metric_table
from museum_mj.lab import claims, figures, stats
from museum_mj.lab.grid import differences

COLOURS = {claims.REPRODUCED: "#4daf4a", claims.FAILED: "#e41a1c", claims.UNSURE: "#bdbdbd"}
RATIO_KEYS = {"all_adjust.decrease_ratio", "all_adjust.rule"}
WASTE = metric_table.metric("waste").key  # the row key of the paper's Figure 3


def variant_changes(manifest: dict[str, Any]) -> dict[str, str]:
    """variant -> its parameters that differ from the 'default' variant ('' for default)."""
    reference: dict[tuple[str, str], dict[str, Any]] = {}
    by_variant: dict[str, dict[tuple[str, str], dict[str, Any]]] = defaultdict(dict)
    for entry in manifest.values():
        key = (entry["scenario"], entry["group"])
        by_variant[entry["variant"]][key] = entry["resolved"]
        if entry["variant"] == "default":
            reference[key] = entry["resolved"]
    out = {}
    for variant, configs in by_variant.items():
        found: list[str] = []
        for key, resolved in configs.items():
            for line in differences(reference.get(key, resolved), resolved):
                if not line.startswith("robots") and line not in found:
                    found.append(line)
        out[variant] = "; ".join(found)
    return out


def _changed_keys(text: str) -> set[str]:
    return {part.split(":")[0].strip() for part in text.split(";") if part.strip()}


def claims_matrix(
    rows: list[dict[str, Any]],
    backend: str,
    verdicts: dict[tuple[str, str], list[claims.Verdict]] | None = None,
) -> dict[str, list[claims.Verdict]]:
    """variant -> the five verdicts on that variant's rows of `backend`; taken from
    `verdicts` ((variant, backend) -> the five, the report's `judge`) when given."""
    by_variant: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        if r["backend"] == backend:
            by_variant[r.get("variant", "default")].append(r)
    if verdicts is not None:
        return {v: verdicts[(v, backend)] for v in by_variant}
    return {v: claims.verdicts(vrows) for v, vrows in by_variant.items()}


def _order(matrix: dict[str, Any]) -> list[str]:
    return (["default"] if "default" in matrix else []) + sorted(set(matrix) - {"default"})


def matrix_markdown(matrix: dict[str, list[claims.Verdict]], changes: dict[str, str]) -> str:
    head = "| variant | changes | " + " | ".join(claims.CLAIMS) + " |"
    lines = [head, "|" + "---|" * (2 + len(claims.CLAIMS))]
    for variant in _order(matrix):
        cells = [f"{v.verdict}: {v.short}" for v in matrix[variant]]
        lines.append(
            f"| {variant} | {changes.get(variant, '') or '-'} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)


def where_lines(matrix: dict[str, list[claims.Verdict]]) -> list[str]:
    """Per claim: the variants where it is reproduced, not reproduced, inconclusive."""
    lines = []
    for i, (claim, text) in enumerate(claims.CLAIMS.items()):
        by: dict[str, list[str]] = defaultdict(list)
        for variant in _order(matrix):
            by[matrix[variant][i].verdict].append(variant)
        parts = [
            f"{verdict} under {', '.join(by[verdict])}"
            for verdict in (claims.REPRODUCED, claims.FAILED, claims.UNSURE)
            if by[verdict]
        ]
        lines.append(f"- **{claim}** ({text}): " + "; ".join(parts) + ".")
    return lines


LABEL_WRAP = 72  # characters per line of a row label (wrapped at word boundaries)
LABEL_LINES = 2  # lines of a row label at most; REPORT.md's table gives every change in full
LABEL_FONT = 7  # pt, row labels and cell texts
LINE_IN = 0.135  # in, height of one line of 7 pt text
CHAR_IN = 0.056  # in, mean width of one character of 7 pt text
FOOTNOTE = (
    "Cells: C1 waste L/A/P s (hom het); C2 draw rate hom/het; C3 share of |d| 1.0 (hom) / 0.5 "
    "(het); C4 largest paired difference; C5 free robots L/A/P. Green reproduced, red not "
    "reproduced, grey inconclusive (95 % intervals)."
)


def map_labels(variants: list[str], changes: dict[str, str]) -> list[str]:
    """Each variant's row label, "variant: what it changes", wrapped at word boundaries
    (`LABEL_LINES` lines at most, "..." where more was cut)."""
    return [
        textwrap.fill(
            f"{v}: {changes[v]}" if changes.get(v) else v,
            LABEL_WRAP,
            break_long_words=False,
            max_lines=LABEL_LINES,
            placeholder=" ...",
        )
        for v in variants
    ]


def map_figure(
    matrix: dict[str, list[claims.Verdict]], changes: dict[str, str], path: Path, title: str
) -> None:
    """Variants x claims, each cell coloured by its verdict. The figure is sized from the
    number of rows, the lines of the tallest label and the longest label line (inches)."""
    plt = figures._pyplot()
    variants = _order(matrix)
    n_claims = len(claims.CLAIMS)
    labels = map_labels(variants, changes)
    lines_per_row = max(label.count("\n") + 1 for label in labels)
    longest = max(len(line) for label in labels for line in label.splitlines())
    row_in = max(0.28, LINE_IN * lines_per_row + 0.08)
    cell_in = 1.6
    label_in = CHAR_IN * longest + 0.2
    legend_in = 1.3
    width = label_in + cell_in * n_claims + legend_in
    height = row_in * len(variants) + 1.6  # title, claim names, footnote
    fig = plt.figure(figsize=(width, height))
    ax = fig.add_axes(
        (
            label_in / width,
            0.75 / height,
            cell_in * n_claims / width,
            row_in * len(variants) / height,
        )
    )
    for y, variant in enumerate(variants):
        for x, verdict in enumerate(matrix[variant]):
            ax.add_patch(plt.Rectangle((x, y), 1, 1, color=COLOURS[verdict.verdict], ec="white"))
            ax.text(x + 0.5, y + 0.5, verdict.short, ha="center", va="center", fontsize=LABEL_FONT)
    ax.set_xlim(0, n_claims)
    ax.set_ylim(len(variants), 0)
    ax.set_xticks(np.arange(n_claims) + 0.5, list(claims.CLAIMS))
    ax.xaxis.tick_top()
    ax.set_yticks(np.arange(len(variants)) + 0.5, labels, fontsize=LABEL_FONT)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in COLOURS.values()]
    ax.legend(
        handles,
        list(COLOURS),
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        frameon=False,
        fontsize=8,
    )
    ax.set_title(title, pad=22)
    wrap = max(40, int((width - 0.4) / CHAR_IN))
    fig.text(
        0.2 / width,
        0.6 / height,
        textwrap.fill(FOOTNOTE, wrap),
        fontsize=LABEL_FONT,
        ha="left",
        va="top",
    )
    figures.save(fig, path)


def all_adjust_curve(
    rows: list[dict[str, Any]],
    manifest: dict[str, Any],
    changes: dict[str, str],
    backend: str,
    path: Path,
) -> bool:
    """All-adjust waste (1t2r) against the decrease ratio, per rule and group; False if the
    grid holds no ratio variants."""
    resolved = {
        e["variant"]: e["resolved"]
        for e in manifest.values()
        if e["scenario"] == "1t2r" and e["group"] == "homogeneous"
    }
    chosen = [
        v for v, text in changes.items() if v in resolved and _changed_keys(text) <= RATIO_KEYS
    ]
    if len(chosen) < 3:
        return False
    waste: dict[tuple[str, str], list[float]] = defaultdict(list)
    for r in rows:
        if r["backend"] == backend and r["scenario"] == "1t2r" and r.get("variant") in chosen:
            waste[(r["variant"], r["group"], r["mode"])].append(r[WASTE])
    plt = figures._pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, group in zip(axes, figures.GROUPS, strict=True):
        lines: dict[str, list[tuple[float, stats.Interval]]] = defaultdict(list)
        for v in chosen:
            aa = resolved[v]["all_adjust"]
            values = waste.get((v, group, "all-adjust"))
            if values:
                lines[aa["rule"]].append((aa["decrease_ratio"], stats.mean_interval(values)))
        for i, (rule, points) in enumerate(sorted(lines.items())):
            points.sort(key=lambda p: p[0])  # by ratio: two variants may share one
            x = [p[0] for p in points]
            ax.errorbar(
                x,
                [p[1].estimate for p in points],
                yerr=[np.nan_to_num(p[1].half_width) for p in points],
                marker="o",
                capsize=3,
                color=f"C{2 * i + 1}",  # C2 is the learning reference
                label=f"all-adjust, {rule}",
            )
        learning = waste.get(("default", group, "learning"))
        if learning:
            ref = stats.mean_interval(learning)
            ax.axhline(
                ref.estimate,
                color="C2",
                linestyle="--",
                label=f"learning (default reading) {ref.estimate:.0f} s",
            )
        ax.set_xlabel("all-adjust weight decrease ratio (AWDR)")
        ax.set_title(f"1 target + 2 robots, {group}")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), frameon=False, fontsize=8)
    axes[0].set_ylabel("waste time [s of 640 s]")
    fig.suptitle(f"All-adjust against its decrease ratio ({backend}; 95 % CI)", y=1.03)
    figures.save(fig, path)
    return True


def section(
    rows: list[dict[str, Any]],
    manifest: dict[str, Any],
    out: Path,
    verdicts: dict[tuple[str, str], list[claims.Verdict]] | None = None,
) -> list[str]:
    """The report's sensitivity section (Markdown lines); draws its figures into `out`.
    verdicts: as `claims_matrix`."""
    changes = variant_changes(manifest)
    lines = ["## Sensitivity: every claim under every variant", ""]
    for backend in sorted({r["backend"] for r in rows}):
        matrix = claims_matrix(rows, backend, verdicts)
        name = f"sensitivity_map_{backend}.png"
        map_figure(
            matrix, changes, out / name, f"The paper's claims under each reading ({backend})"
        )
        lines += [
            f"### {backend}",
            "",
            *where_lines(matrix),
            "",
            matrix_markdown(matrix, changes),
            "",
            f"![{name}]({name})",
            "",
        ]
        curve = f"all_adjust_ratio_{backend}.png"
        if all_adjust_curve(rows, manifest, changes, backend, out / curve):
            lines += [f"![{curve}]({curve})", ""]
    return lines
