"""Closed-loop fidelity: what real wheel-floor physics changes, from a sweep on both backends.

The same seeds run on `mujoco` and on the `kinematic` twin, so each metric's difference
mujoco - kinematic is taken seed by seed (a paired 95 % interval) per configuration and mode.
A claim survives physics when its verdict is the same on both backends.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from museum_mj.lab import claims, stats

METRICS = (
    ("waste_time_s", "waste time [s]", 1),
    ("mean_targets_observed", "targets observed", 3),
    ("mean_free_robots", "free robots", 3),
)


def paired_backend_table(rows: list[dict[str, Any]], variant: str = "default") -> list[str]:
    """Markdown: per (scenario, group, mode), mujoco - kinematic for each metric."""
    cells: dict[tuple[str, str, str, str], dict[int, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        if r.get("variant", "default") == variant:
            cells[(r["scenario"], r["group"], r["mode"], r["backend"])][r["seed"]] = r
    head = (
        "| scenario | group | mode | seeds | "
        + " | ".join(f"{label}: mujoco - kinematic" for _, label, _ in METRICS)
        + " |"
    )
    lines = [head, "|" + "---|" * (4 + len(METRICS))]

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
        for key, _, digits in METRICS:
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


def survival_lines(rows: list[dict[str, Any]], variant: str = "default") -> list[str]:
    """One plain sentence per claim: does its verdict survive physics?"""
    by_backend: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("variant", "default") == variant:
            by_backend[r["backend"]].append(r)
    if not {"mujoco", "kinematic"} <= set(by_backend):
        return []
    twin = claims.verdicts(by_backend["kinematic"])
    physics = claims.verdicts(by_backend["mujoco"])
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


def section(rows: list[dict[str, Any]]) -> list[str]:
    """The report's closed-loop fidelity section; empty unless both backends ran."""
    variants = {r.get("variant", "default") for r in rows}
    variant = "default" if "default" in variants or len(variants) != 1 else variants.pop()
    survival = survival_lines(rows, variant)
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
