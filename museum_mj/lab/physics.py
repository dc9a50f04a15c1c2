"""Closed-loop fidelity: what real wheel-floor physics changes, from a sweep on both backends.

The same seeds run on a physical backend (`mujoco`) and on the twin (`kinematic`), so each
metric's difference physics - twin is taken seed by seed (a paired 95 % interval) per
configuration and mode. A claim survives physics when its verdict is the same on both
backends. Every physical backend with rows is paired with the twin, each in its own table
(`museum_mj.sim.backend_table`: the roles come from the backends' capabilities, read without
importing any backend). The metrics are the paper's (`museum_mj.metric_table.paper_metrics`),
with their own digits; the verdicts are the report's (`museum_mj.lab.report.judge`), passed
in, else judged here.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from museum_mj import metric_table
from museum_mj.lab import claims, stats
from museum_mj.sim import backend_table

Verdicts = dict[tuple[str, str], list[claims.Verdict]]  # (variant, backend) -> the five


def _column(m: metric_table.Metric) -> str:
    return f"{m.label} [{m.unit}]" if m.unit else m.label


def paired_backends(rows: list[dict[str, Any]], variant: str = "default") -> list[str]:
    """The physical backends of `rows` (of `variant`) that can be paired with the twin: both
    have rows; in registration order. Empty when the twin has no rows."""
    present = {r["backend"] for r in rows if r.get("variant", "default") == variant}
    twin = backend_table.twin()
    if twin not in present:
        return []
    return [b for b in backend_table.physical(opt_in=True) if b in present]


def paired_backend_table(
    rows: list[dict[str, Any]], variant: str = "default", backend: str | None = None
) -> list[str]:
    """Markdown: per (scenario, group, mode), `backend` - twin for each metric.
    backend: a physical backend (default: the first registered, mujoco)."""
    physical = backend or backend_table.physical()[0]
    twin_name = backend_table.twin()
    cells: dict[tuple[str, str, str, str], dict[int, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        if r.get("variant", "default") == variant:
            cells[(r["scenario"], r["group"], r["mode"], r["backend"])][r["seed"]] = r
    paired = metric_table.paper_metrics()
    head = (
        "| scenario | group | mode | seeds | "
        + " | ".join(f"{_column(m)}: {physical} - {twin_name}" for m in paired)
        + " |"
    )
    lines = [head, "|" + "---|" * (4 + len(paired))]

    def order(key: tuple[str, str, str]) -> tuple[Any, ...]:
        mode = key[2]
        rank = claims.MODES.index(mode) if mode in claims.MODES else len(claims.MODES)
        return (key[0], key[1], rank, mode)

    keys = sorted({k[:3] for k in cells}, key=order)
    for scenario, group, mode in keys:
        physics = cells.get((scenario, group, mode, physical), {})
        twin = cells.get((scenario, group, mode, twin_name), {})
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
    rows: list[dict[str, Any]],
    variant: str = "default",
    verdicts: Verdicts | None = None,
    backend: str | None = None,
) -> list[str]:
    """One plain sentence per claim: does its verdict survive physics? Empty unless both the
    twin and `backend` (a physical backend; default: the first registered, mujoco) have rows.
    verdicts: the (variant, backend) verdicts already judged (else judged here from `rows`)."""
    physical = backend or backend_table.physical()[0]
    twin_name = backend_table.twin()
    by_backend: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("variant", "default") == variant:
            by_backend[r["backend"]].append(r)
    if not {physical, twin_name} <= set(by_backend):
        return []
    if verdicts is None:
        twin = claims.verdicts(by_backend[twin_name])
        physics = claims.verdicts(by_backend[physical])
    else:
        twin, physics = verdicts[(variant, twin_name)], verdicts[(variant, physical)]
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
    """The report's closed-loop fidelity section: each physical backend with rows against
    the twin (a table and the claims' survival), under a heading of its own when there are
    several; empty unless the twin and a physical backend ran. verdicts: as `survival_lines`."""
    variants = {r.get("variant", "default") for r in rows}
    variant = "default" if "default" in variants or len(variants) != 1 else variants.pop()
    backends = paired_backends(rows, variant)
    twin = backend_table.twin()
    lines: list[str] = []
    for backend in backends:
        survival = survival_lines(rows, variant, verdicts, backend)
        heading = [f"### {backend} against the twin", ""] if len(backends) > 1 else []
        lines += [
            *heading,
            f"Paired on seeds: {backend} minus {twin}, mean [95 % CI]; * marks an interval "
            "that excludes 0.",
            "",
            *paired_backend_table(rows, variant, backend),
            "",
            *survival,
            "",
        ]
    if not lines:
        return []
    return [f"## Physics against the twin (closed loop, variant {variant})", "", *lines]
