"""The joint map's analysis: per reading the claims' statistics, then indices and regions.

For every reading (a variant of the joint-map grid, `museum_mj.lab.jointmap.space`) and each claim
one scalar statistic, a one-sided p-value and the verdict of `museum_mj.lab.claims`:

    C1  waste: the smallest of the four seed-paired differences A - L and P - A (1t2r, per
        group), s; > 0 where the ordering holds. p: the largest of their paired t p-values.
    C2  the draw rate in state (1, 1), both groups pooled; < 1/3 where the claim holds. p:
        the largest of the exact binomial p (each group below 1/3) and Fisher's exact p
        (homogeneous above heterogeneous), the p-value beside claims.py's Newcombe interval.
    C3  the smaller of the two shares (homogeneous |d| = 1.0, heterogeneous |d| = 0.5 among
        differing pairs); > 0.5 where it holds. p: the larger of the exact binomial p (> 0.5).
    C4  the largest |seed-paired difference| of targets observed between two modes (3t3r,
        both groups), targets; < EQUAL_MARGIN where it holds. p: the largest of the three
        equivalence (TOST) p-values, two paired t tests against -margin and +margin each.
    C5  free robots: the smaller of the differences L - A and A - P (3t3r), robots; > 0
        where it holds. p: the larger of their paired t p-values.

A claim is a conjunction of comparisons, so its p-value is the largest of theirs (an
intersection-union test, valid without correction inside the claim). A one-sided p below
ALPHA = 0.025 is the same decision as claims.py's 95 % interval clear of the boundary (exactly
for the t intervals of C1, C4, C5; for the rates of C2 and C3 the exact tests stand beside
Wilson and Newcombe intervals, which agree but for counts at the boundary). Across readings
each claim's p-values are adjusted (Holm: family-wise error; Benjamini-Hochberg: false
discovery rate) before a reading counts as one where the claim holds.

Indices: the design is read back from the readings' order and values (a Morris design's
trajectories change one choice per step; a Saltelli design's blocks are A, AB_1 .. AB_D, B)
and SALib gives Morris' mu* (with its bootstrap 95 % interval), mu and sigma, in the
statistic's units per the choice's whole range, or Sobol' S1 and ST.

Written into the folder, atomically: JOINTMAP.md, jointmap.csv (one row per reading; not
summary.csv, which `python -m museum_mj.report` writes there per configuration),
jointmap_indices.png and jointmap_scatter.png.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats as sps

from museum_mj.atomic import write_atomic
from museum_mj.lab import claims, figures, stats
from museum_mj.lab.jointmap.space import KEYS, REFERENCE, SPACE, problem, reading_index
from museum_mj.lab.sensitivity import COLOURS
from museum_mj.lab.store import folder_rules, inside, read_manifest, read_rows
from museum_mj.sim.scenario import ConfigError

ALPHA = 0.025  # one-sided: the decision of a two-sided 95 % interval
CLAIMS = tuple(claims.CLAIMS)
UNITS = {"C1": "s", "C2": "", "C3": "", "C4": "targets", "C5": "robots"}
HOLDS = {"C1": "> 0", "C2": "< 1/3", "C3": "> 0.5", "C4": f"< {claims.EQUAL_MARGIN}", "C5": "> 0"}
BOUNDARY = {"C1": 0.0, "C2": claims.CHANCE_DRAW, "C3": 0.5, "C4": claims.EQUAL_MARGIN, "C5": 0.0}
JOINT = ("C1", "C4", "C5")
INDEX_NAMES = {
    "morris": ("mu_star", "mu_star_conf", "mu", "sigma"),
    "sobol": ("S1", "S1_conf", "ST", "ST_conf"),
}  # the claims whose common region the issue asks for


@dataclass(frozen=True)
class Statistic:
    """One claim on one reading: its scalar statistic, one-sided p-value and verdict."""

    value: float
    p: float
    verdict: str


def holm(p: list[float]) -> list[float]:
    """Holm's step-down adjusted p-values (family-wise error); NaN counts as 1."""
    q = np.nan_to_num(np.asarray(p, dtype=float), nan=1.0)
    order = np.argsort(q, kind="stable")
    m = len(q)
    adjusted = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * q[order]))
    out = np.empty(m)
    out[order] = adjusted
    return out.tolist()


def benjamini_hochberg(p: list[float]) -> list[float]:
    """Benjamini-Hochberg adjusted p-values (false discovery rate); NaN counts as 1."""
    if not p:
        return []
    q = np.nan_to_num(np.asarray(p, dtype=float), nan=1.0)
    return sps.false_discovery_control(q, method="bh").tolist()


ADJUST = {"holm": holm, "bh": benjamini_hochberg}


def _t_p(diffs: list[float], boundary: float, alternative: str) -> float:
    """One-sided one-sample t p-value of the mean against `boundary`; NaN for < 2 values;
    with no spread, 0 or 1 by the side the mean lies on (as claims.py reads identical modes)."""
    a = np.asarray(diffs, dtype=float)
    if len(a) < 2:
        return math.nan
    if np.ptp(a) == 0:
        above = a[0] > boundary
        return 0.0 if above == (alternative == "greater") and a[0] != boundary else 1.0
    return float(sps.ttest_1samp(a, boundary, alternative=alternative).pvalue)


def _least(values: list[float]) -> float:
    """The smallest value, NaN if any is NaN (Python's min would skip it by position)."""
    return math.nan if any(v != v for v in values) else min(values)


def _most(values: list[float]) -> float:
    """The largest value, NaN if any is NaN."""
    return math.nan if any(v != v for v in values) else max(values)


def _paired(a: dict[Any, float], b: dict[Any, float]) -> list[float]:
    return [a[s] - b[s] for s in sorted(set(a) & set(b))]


def _waste(ix: claims.Rows) -> tuple[float, float]:
    values, ps = [], []
    for group in ("homogeneous", "heterogeneous"):
        got = {
            m: claims._metric(ix.get(("1t2r", group, m), {}), "waste_time_s") for m in claims.MODES
        }
        for hi, lo in (("all-adjust", "learning"), ("apf", "all-adjust")):
            d = _paired(got[hi], got[lo])
            values.append(float(np.mean(d)) if d else math.nan)
            ps.append(_t_p(d, 0.0, "greater"))
    return _least(values), _most(ps)


def _draws(ix: claims.Rows) -> tuple[float, float, dict[str, float]]:
    counts = {g: claims._draws(ix, g) for g in ("homogeneous", "heterogeneous")}
    (kh, nh), (ke, ne) = counts["homogeneous"], counts["heterogeneous"]
    extra = {f"C2_{g[:3]}_rate": k / n if n else math.nan for g, (k, n) in counts.items()}
    if nh == 0 or ne == 0:
        return math.nan, math.nan, extra
    ps = [stats.binomial_p(k, n, claims.CHANCE_DRAW, "less") for k, n in counts.values()]
    ps.append(float(sps.fisher_exact([[kh, nh - kh], [ke, ne - ke]], "greater").pvalue))
    return (kh + ke) / (nh + ne), _most(ps), extra


def _difference_size(ix: claims.Rows) -> tuple[float, float]:
    shares, ps = [], []
    for group, want_high in (("homogeneous", True), ("heterogeneous", False)):
        rows = ix.get(("1t2r", group, "learning"), {})
        values = [r.get("weight_difference_11") for r in rows.values()]
        diffs = [abs(d) for d in values if d]  # None (undecided) and 0 (a draw) left out
        if not diffs:
            return math.nan, math.nan
        k = sum((d > 0.75) == want_high for d in diffs)
        shares.append(k / len(diffs))
        ps.append(stats.binomial_p(k, len(diffs), 0.5, "greater"))
    return _least(shares), _most(ps)


def _targets_equal(ix: claims.Rows) -> tuple[float, float]:
    got = {m: claims._pooled(ix, m, "mean_targets_observed") for m in claims.MODES}
    spread, ps = 0.0, []
    for a, b in (("apf", "all-adjust"), ("apf", "learning"), ("all-adjust", "learning")):
        d = _paired(got[a], got[b])
        if not d:
            return math.nan, math.nan
        spread = max(spread, abs(float(np.mean(d))))
        m = claims.EQUAL_MARGIN
        ps.append(_most([_t_p(d, -m, "greater"), _t_p(d, m, "less")]))
    return spread, _most(ps)


def _free_robots(ix: claims.Rows) -> tuple[float, float]:
    got = {m: claims._pooled(ix, m, "mean_free_robots") for m in claims.MODES}
    values, ps = [], []
    for hi, lo in (("learning", "all-adjust"), ("all-adjust", "apf")):
        d = _paired(got[hi], got[lo])
        values.append(float(np.mean(d)) if d else math.nan)
        ps.append(_t_p(d, 0.0, "greater"))
    return _least(values), _most(ps)


def reading_statistics(rows: list[dict[str, Any]]) -> tuple[dict[str, Statistic], dict[str, float]]:
    """The five claims' statistics on one reading's rows (one backend and engine), and the
    two groups' draw rates beside them."""
    ix = claims.index(rows)
    verdict = {v.claim: v.verdict for v in claims.verdicts(rows)}
    c2, p2, extra = _draws(ix)
    pairs = {
        "C1": _waste(ix),
        "C2": (c2, p2),
        "C3": _difference_size(ix),
        "C4": _targets_equal(ix),
        "C5": _free_robots(ix),
    }
    return {c: Statistic(v, p, verdict[c]) for c, (v, p) in pairs.items()}, extra


def reading_parameters(manifest: dict[str, Any]) -> dict[str, dict[str, float]]:
    """variant -> its value of every choice of the space, from configs.json's resolved
    scenarios (all configurations of a variant must agree)."""
    out: dict[str, dict[str, float]] = {}
    for entry in manifest.values():
        values = {}
        for c in SPACE:
            value = entry["resolved"].get(c.section, {}).get(c.field)
            if not isinstance(value, int | float):
                raise ConfigError(f"configs.json: variant {entry['variant']!r} has no {c.key}")
            values[c.key] = float(value)
        known = out.setdefault(entry["variant"], values)
        if known != values:
            raise ConfigError(f"configs.json: variant {entry['variant']!r} is two readings")
    return out


def design_kind(x: np.ndarray) -> str:
    """'morris' when the readings form Morris trajectories (D + 1 points, each step changing
    one choice, every choice once), 'sobol' when they form Saltelli blocks (A, AB_1 .. AB_D,
    B), else '' (no indices)."""
    n, d = x.shape
    if n and n % (d + 1) == 0:
        blocks = x.reshape(-1, d + 1, d)
        steps = np.diff(blocks, axis=1) != 0
        if (steps.sum(axis=2) == 1).all() and (steps.sum(axis=1) == 1).all():
            return "morris"
    if n and n % (d + 2) == 0:
        blocks = x.reshape(-1, d + 2, d)
        a, b = blocks[:, 0], blocks[:, -1]
        ok = all(
            np.allclose(np.delete(blocks[:, i + 1], i, axis=1), np.delete(a, i, axis=1))
            and np.allclose(blocks[:, i + 1, i], b[:, i])
            for i in range(d)
        )
        if ok:
            return "sobol"
    return ""


def indices(kind: str, x: np.ndarray, y: np.ndarray, seed: int = 0) -> dict[str, list[float]]:
    """SALib's indices of y over the design x: Morris mu_star, mu_star_conf, mu, sigma, or
    Sobol' S1, S1_conf, ST, ST_conf, one value per choice. Morris trajectories (Saltelli
    blocks) holding a NaN are left out; {} when none is left."""
    from SALib.analyze import morris, sobol

    if kind not in INDEX_NAMES:
        raise ConfigError(f"indices: kind must be one of {list(INDEX_NAMES)}, got {kind!r}")
    d = x.shape[1]
    size = d + 1 if kind == "morris" else d + 2
    keep = ~np.isnan(y.reshape(-1, size)).any(axis=1)
    if not keep.any():
        return {}
    xk = x.reshape(-1, size, d)[keep].reshape(-1, d)
    yk = y.reshape(-1, size)[keep].reshape(-1)
    with warnings.catch_warnings():  # one trajectory: sigma and the intervals are NaN, shown "-"
        warnings.simplefilter("ignore", RuntimeWarning)
        if kind == "morris":
            si = morris.analyze(problem(), xk, yk, num_levels=4, num_resamples=1000, seed=seed)
        else:
            si = sobol.analyze(problem(), yk, calc_second_order=False, seed=seed)
    return {k: [float(v) for v in si[k]] for k in INDEX_NAMES[kind]}


def _select(rows: list[dict[str, Any]], backend: str | None) -> list[dict[str, Any]]:
    backends = sorted({r["backend"] for r in rows})
    if backend is None:
        if len(backends) > 1:
            raise ConfigError(f"rows of backends {backends}: choose one with --backend")
        backend = backends[0]
    chosen = [r for r in rows if r["backend"] == backend]
    if not chosen:
        raise ConfigError(f"no rows of backend {backend!r}; the folder holds {backends}")
    engines = sorted({r["engine"] for r in chosen})
    if len(engines) > 1:
        raise ConfigError(f"rows of the engines {engines}: the joint map reads one")
    return chosen


def analyse(out: Path, backend: str | None = None, adjust: str = "holm") -> dict[str, Any]:
    """Everything JOINTMAP.md shows, from a results folder (checked under the folder rules of
    `museum_mj.lab.store`, as `python -m museum_mj.report` reads it)."""
    store = out / "results.jsonl"
    rows, _ = read_rows(store)
    if not rows:
        raise ConfigError(f"no results in {store}")
    manifest = read_manifest(out / "configs.json")
    if not manifest:
        raise ConfigError(f"{out / 'configs.json'}: missing; the readings' values are in it")
    folder_rules(rows, manifest, str(store))
    rows = _select(rows, backend)
    params = reading_parameters(manifest)
    by_variant: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        by_variant[r.get("variant", "default")].append(r)
    # every reading of configs.json, in the design's order; one without rows (a sweep not
    # yet finished) has NaN statistics, so the design's structure stays whole
    variants = sorted((v for v in params if reading_index(v) is not None), key=reading_index)
    if not variants:
        raise ConfigError(f"{out / 'configs.json'}: no readings (variants r000, r001, ...)")
    table = []
    for v in variants:
        st, extra = reading_statistics(by_variant.get(v, []))
        table.append({"variant": v, "values": params[v], "stats": st, "extra": extra})
    reference = None
    if REFERENCE in params and by_variant.get(REFERENCE):
        st, extra = reading_statistics(by_variant[REFERENCE])
        reference = {"variant": REFERENCE, "values": params[REFERENCE], "stats": st, "extra": extra}
    for c in CLAIMS:
        ps = [e["stats"][c].p for e in table]
        for name, fn in ADJUST.items():
            for e, q in zip(table, fn(ps), strict=True):
                e.setdefault("adjusted", {})[(c, name)] = q
    for e in table:
        e["holds"] = {c: e["adjusted"][(c, adjust)] < ALPHA for c in CLAIMS}
    x = np.array([[e["values"][k] for k in KEYS] for e in table]).reshape(-1, len(KEYS))
    kind = design_kind(x)
    sens = {}
    if kind:
        for c in CLAIMS:
            y = np.array([e["stats"][c].value for e in table], dtype=float)
            sens[c] = indices(kind, x, y)
    return {
        "table": table,
        "reference": reference,
        "kind": kind,
        "indices": sens,
        "adjust": adjust,
        "backend": rows[0]["backend"],
        "engine": rows[0]["engine"],
        "episodes": min(len({r["seed"] for r in rs}) for rs in by_variant.values()),
        "steps": rows[0]["steps"],
    }


def csv_text(table: list[dict[str, Any]]) -> str:
    """One row per reading: its values, then per claim statistic, p, Holm and BH p, verdict."""
    head = ["variant", *KEYS]
    for c in CLAIMS:
        head += [f"{c}_statistic", f"{c}_p", f"{c}_p_holm", f"{c}_p_bh", f"{c}_verdict"]
    head += ["C2_hom_rate", "C2_het_rate"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for e in table:
        line = [e["variant"], *(e["values"][k] for k in KEYS)]
        for c in CLAIMS:
            s = e["stats"][c]
            line += [s.value, s.p, e["adjusted"][(c, "holm")], e["adjusted"][(c, "bh")], s.verdict]
        line += [e["extra"]["C2_hom_rate"], e["extra"]["C2_het_rate"]]
        w.writerow(line)
    return buf.getvalue()


def _g(v: float) -> str:
    return "-" if v != v else f"{v:.3g}"


def reference_lines(result: dict[str, Any]) -> list[str]:
    """The default reading's statistics and verdicts (outside the design and the
    adjustment), for comparison; nothing when the folder has no default variant."""
    ref = result["reference"]
    if ref is None:
        return []
    values = ", ".join(f"{c.field} {ref['values'][c.key]:g}" for c in SPACE)
    cells = [f"{c}: {_g(s.value)} (p {_g(s.p)}, {s.verdict})" for c, s in ref["stats"].items()]
    return [
        "## The default reading, for reference",
        "",
        f"{values}: " + "; ".join(cells) + ".",
        "",
    ]


def region_lines(result: dict[str, Any]) -> list[str]:
    """Per claim: how many readings hold it (raw, Holm, BH) and, per choice, the range of
    values over the readings where it holds after the chosen adjustment."""
    table, adjust = result["table"], result["adjust"]
    head = "| claim | holds where | reproduced (raw) | not reproduced (raw) | Holm | BH | "
    head += " | ".join(f"`{k}`" for k in KEYS) + " |"
    lines = [head, "|" + "---|" * (6 + len(KEYS))]
    for c in CLAIMS:
        raw = sum(e["stats"][c].verdict == claims.REPRODUCED for e in table)
        failed = sum(e["stats"][c].verdict == claims.FAILED for e in table)
        counts = [sum(e["adjusted"][(c, a)] < ALPHA for e in table) for a in ("holm", "bh")]
        held = [e for e in table if e["holds"][c]]
        ranges = [
            f"{min(e['values'][k] for e in held):.3g} .. {max(e['values'][k] for e in held):.3g}"
            if held
            else "-"
            for k in KEYS
        ]
        lines.append(
            f"| {c} | {HOLDS[c]} | {raw} | {failed} | {counts[0]} | {counts[1]} | "
            + " | ".join(ranges)
            + " |"
        )
    lines += ["", f"Ranges: the values of the readings where the claim holds after {adjust}."]
    return lines


def joint_lines(result: dict[str, Any], limit: int = 20) -> list[str]:
    """The readings where C1, C4 and C5 all hold (after adjustment), best C1 first."""
    held = [e for e in result["table"] if all(e["holds"][c] for c in JOINT)]
    if not held:
        return [f"No reading holds {', '.join(JOINT)} together after {result['adjust']}."]
    held.sort(key=lambda e: -e["stats"]["C1"].value)
    head = "| reading | " + " | ".join(f"`{k}`" for k in KEYS) + " | C1 s | C4 | C5 | C2 |"
    lines = [
        f"{len(held)} readings hold {', '.join(JOINT)} together"
        + (f" (the first {limit} shown):" if len(held) > limit else ":"),
        "",
        head,
        "|" + "---|" * (5 + len(KEYS)),
    ]
    for e in held[:limit]:
        cells = [f"{e['values'][k]:.3g}" for k in KEYS]
        cells += [_g(e["stats"][c].value) for c in ("C1", "C4", "C5", "C2")]
        lines.append(f"| {e['variant']} | " + " | ".join(cells) + " |")
    return lines


def index_lines(result: dict[str, Any]) -> list[str]:
    if not result["kind"]:
        return ["The readings form neither Morris trajectories nor Saltelli blocks: no indices."]
    morris = result["kind"] == "morris"
    lines = [
        "Morris: mu* [95 % bootstrap] / sigma, in the statistic's units per the choice's "
        "whole range."
        if morris
        else "Sobol': S1 [95 %] / ST [95 %].",
        "",
        "| claim | " + " | ".join(f"`{k}`" for k in KEYS) + " |",
        "|" + "---|" * (1 + len(KEYS)),
    ]
    for c, si in result["indices"].items():
        if not si:
            lines.append(f"| {c} | " + " | ".join("-" for _ in KEYS) + " |")
            continue
        if morris:
            cells = [
                f"{_g(m)} [±{_g(h)}] / {_g(s)}"
                for m, h, s in zip(si["mu_star"], si["mu_star_conf"], si["sigma"], strict=True)
            ]
        else:
            cells = [
                f"{_g(a)} [±{_g(b)}] / {_g(t)} [±{_g(u)}]"
                for a, b, t, u in zip(si["S1"], si["S1_conf"], si["ST"], si["ST_conf"], strict=True)
            ]
        lines.append(f"| {c} ({UNITS[c] or 'rate'}) | " + " | ".join(cells) + " |")
    return lines


def indices_figure(result: dict[str, Any], path: Path) -> bool:
    """Bar charts of the indices, one panel per claim; False when there are none."""
    if not result["indices"] or not any(result["indices"].values()):
        return False
    plt = figures._pyplot()
    morris = result["kind"] == "morris"
    fig, axes = plt.subplots(1, len(CLAIMS), figsize=(3.2 * len(CLAIMS), 3.6), sharey=False)
    x = np.arange(len(KEYS))
    for ax, c in zip(axes, CLAIMS, strict=True):
        si = result["indices"].get(c)
        if si:
            a, b = ("mu_star", "sigma") if morris else ("S1", "ST")
            err = si["mu_star_conf"] if morris else si["S1_conf"]
            ax.bar(x - 0.2, si[a], 0.4, yerr=np.nan_to_num(err), capsize=2, label=a)
            ax.bar(
                x + 0.2,
                si[b],
                0.4,
                yerr=None if morris else np.nan_to_num(si["ST_conf"]),
                capsize=2,
                label=b,
            )
        ax.set_xticks(x, [k.split(".")[1] for k in KEYS], rotation=60, ha="right", fontsize=7)
        ax.set_title(f"{c} ({UNITS[c] or 'rate'})", fontsize=9)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Joint map: {'Morris' if morris else 'Sobol'} indices per claim statistic")
    figures.save(fig, path)
    return True


def scatter_figure(result: dict[str, Any], path: Path) -> None:
    """Each claim statistic against each choice, coloured by claims.py's verdict; a black
    edge marks the readings where the claim holds after adjustment, a dashed line the
    claim's boundary."""
    plt = figures._pyplot()
    table = result["table"]
    fig, axes = plt.subplots(
        len(CLAIMS),
        len(SPACE),
        figsize=(2.3 * len(SPACE), 2.0 * len(CLAIMS)),
        squeeze=False,
        layout="constrained",
    )
    for i, c in enumerate(CLAIMS):
        y = [e["stats"][c].value for e in table]
        colour = [COLOURS[e["stats"][c].verdict] for e in table]
        edge = ["black" if e["holds"][c] else "none" for e in table]
        for j, choice in enumerate(SPACE):
            ax = axes[i][j]
            ax.scatter([e["values"][choice.key] for e in table], y, c=colour, edgecolors=edge, s=14)
            ax.axhline(BOUNDARY[c], color="0.4", linestyle="--", linewidth=0.8)
            pad = 0.04 * (choice.high - choice.low)
            ax.set_xlim(choice.low - pad, choice.high + pad)
            if i == len(CLAIMS) - 1:
                ax.set_xlabel(f"{choice.key} {choice.unit}".strip(), fontsize=7)
            if j == 0:
                ax.set_ylabel(f"{c} {UNITS[c]}".strip(), fontsize=8)
            ax.tick_params(labelsize=6)
    fig.suptitle(
        "Claim statistics against each choice (green reproduced, red not, grey inconclusive; "
        f"black edge: holds after {result['adjust']}; dashed: the claim's boundary)",
        fontsize=9,
    )
    figures.save(fig, path)


def write_jointmap(out: Path, backend: str | None = None, adjust: str = "holm") -> Path:
    """Write OUT/JOINTMAP.md, OUT/jointmap.csv and the figures; returns JOINTMAP.md's path.

    Raises ConfigError (before anything is written) when OUT holds no results, no
    configs.json, breaks a folder rule, or mixes backends or engines."""
    if adjust not in ADJUST:
        raise ConfigError(f"adjust: must be one of {list(ADJUST)}, got {adjust!r}")
    result = analyse(out, backend, adjust)
    for name in ("JOINTMAP.md", "jointmap.csv", "jointmap_indices.png", "jointmap_scatter.png"):
        inside(out, out / name)
    write_atomic(out / "jointmap.csv", csv_text(result["table"]))
    scatter_figure(result, out / "jointmap_scatter.png")
    drawn = indices_figure(result, out / "jointmap_indices.png")
    n = len(result["table"])
    some = {c: any(e["holds"][c] for e in result["table"]) for c in CLAIMS}
    text = [
        f"# The joint map of the readings ({out})",
        "",
        "Generated by `python -m museum_mj.lab.jointmap report` from results.jsonl and "
        f"configs.json: {n} readings, {result['episodes']} episodes x {result['steps']} steps "
        f"each, {result['backend']} ({result['engine']} engine); design read back as "
        f"{result['kind'] or 'none'}. Statistics, p-values and adjustment: "
        "`museum_mj.lab.jointmap.report`. One-sided level "
        f"{ALPHA} per comparison (a 95 % interval), adjusted across the {n} readings per claim "
        f"({result['adjust']}).",
        "",
        "## Reproduced somewhere?",
        "",
        *[
            f"- **{c}** ({claims.CLAIMS[c]}): "
            + ("holds" if some[c] else "holds nowhere")
            + f" after {result['adjust']}."
            for c in CLAIMS
        ],
        "",
        *reference_lines(result),
        "## Where each claim holds",
        "",
        *region_lines(result),
        "",
        f"## Where {', '.join(JOINT)} hold together",
        "",
        *joint_lines(result),
        "",
        "## Global sensitivity",
        "",
        *index_lines(result),
        "",
        *(["![jointmap_indices.png](jointmap_indices.png)", ""] if drawn else []),
        "![jointmap_scatter.png](jointmap_scatter.png)",
        "",
        "Every reading's values, statistics, p-values and verdicts: jointmap.csv.",
        "",
    ]
    path = out / "JOINTMAP.md"
    write_atomic(path, "\n".join(text))
    return path
