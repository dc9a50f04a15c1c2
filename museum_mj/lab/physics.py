"""Closed-loop fidelity: what real wheel-floor physics changes, from a sweep on both backends.

The same seeds run on `mujoco` and on the `kinematic` twin, so each metric's difference
mujoco - kinematic is taken seed by seed (a paired 95 % interval) per configuration and mode.
A claim survives physics when its verdict is the same on both backends. The metrics are the
paper's (`museum_mj.metric_table.paper_metrics`), with their own digits; the verdicts are the
report's (`museum_mj.lab.report.judge`), passed in, else judged here.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from museum_mj import metric_table
from museum_mj.lab import claims, stats

Verdicts = dict[tuple[str, str], list[claims.Verdict]]  # (variant, backend) -> the five


def _column(m: metric_table.Metric) -> str:
    return f"{m.label} [{m.unit}]" if m.unit else m.label


def paired_backend_table(rows: list[dict[str, Any]], variant: str = "default") -> list[str]:
    """Markdown: per (scenario, group, mode), mujoco - kinematic for each metric."""
    cells: dict[tuple[str, str, str, str], dict[int, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        if r.get("variant", "default") == variant:
            cells[(r["scenario"], r["group"], r["mode"], r["backend"])][r["seed"]] = r
    paired = metric_table.paper_metrics()
    head = (
        "| scenario | group | mode | seeds | "
        + " | ".join(f"{_column(m)}: mujoco - kinematic" for m in paired)
        + " |"
    )
    lines = [head, "|" + "---|" * (4 + len(paired))]

    def order(key: tuple[str, str, str]) -> tuple[Any, ...]:
        mode = key[2]
        rank = claims.MODES.index(mode) if mode in claims.MODES else len(claims.MODES)
        return (key[0], key[1], rank, mode)

    keys = sorted({k[:3] for k in cells}, key=order)
    for scenario, group, mode in keys:
        physics = cells.get((scenario, group, mode, "mujoco"), {})
        twin = cells.get((scenario, group, mode, "kinematic"), {})
        seeds = set(physics) & set(twin)
        if not seeds:
            continue
        parts = []
        for m in paired:
            key, digits = m.key, m.paired_digits
            d = stats.paired_difference(
                {s: physics[s][key] for s in seeds}, {s: twin[s][key] for s in seeds}
            )
            mark = " *" if d.above(0) or d.below(0) else ""  # a NaN interval excludes nothing
            parts.append(
                f"{d.estimate:+.{digits}f} [{d.low:+.{digits}f}, {d.high:+.{digits}f}]{mark}"
            )
        lines.append(
            f"| {scenario} | {group} | {mode} | {len(seeds)} | " + " | ".join(parts) + " |"
        )
    return lines


def survival_lines(
    rows: list[dict[str, Any]], variant: str = "default", verdicts: Verdicts | None = None
) -> list[str]:
    """One plain sentence per claim: does its verdict survive physics? verdicts: the
    (variant, backend) verdicts already judged (else judged here from `rows`)."""
    by_backend: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("variant", "default") == variant:
            by_backend[r["backend"]].append(r)
    if not {"mujoco", "kinematic"} <= set(by_backend):
        return []
    if verdicts is None:
        twin = claims.verdicts(by_backend["kinematic"])
        physics = claims.verdicts(by_backend["mujoco"])
    else:
        twin, physics = verdicts[(variant, "kinematic")], verdicts[(variant, "mujoco")]
    lines = []
    for a, b in zip(twin, physics, strict=True):
        if a.verdict == b.verdict == claims.UNSURE:
            sentence = "inconclusive on both backends"
        elif a.verdict == b.verdict:
            sentence = f"{a.verdict} on both backends: the verdict survives physics"
        else:
            sentence = (
                f"{a.verdict} on the twin but {b.verdict} under physics: the verdict "
                "does NOT survive physics"
            )
        lines.append(f"- **{a.claim}** ({claims.CLAIMS[a.claim]}): {sentence}.")
    return lines


def section(rows: list[dict[str, Any]], verdicts: Verdicts | None = None) -> list[str]:
    """The report's closed-loop fidelity section; empty unless both backends ran.
    verdicts: as `survival_lines`."""
    variants = {r.get("variant", "default") for r in rows}
    variant = "default" if "default" in variants or len(variants) != 1 else variants.pop()
    survival = survival_lines(rows, variant, verdicts)
    if not survival:
        return []
    return [
        f"## Physics against the twin (closed loop, variant {variant})",
        "",
        "Paired on seeds: mujoco minus kinematic, mean [95 % CI]; * marks an interval that "
        "excludes 0.",
        "",
        *paired_backend_table(rows, variant),
        "",
        *survival,
        "",
    ]
