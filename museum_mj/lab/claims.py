"""The paper's five claims, each tested on a set of rows with a verdict and its statistic.

    C1  waste time: learning < all-adjust < APF, 1 target + 2 robots, both groups (Figure 3)
    C2  draws in state (1, 1) are rarer than chance (1/3 for two robots picking among three
        weights), homogeneous 24 %, heterogeneous 15 %, heterogeneous < homogeneous (Figs 4, 5);
        each rate is also set against the paper's own sample (24 and 15 of 100 episodes) by
        a two-sample Newcombe interval, since the paper's figures have their own
        uncertainty: a rate clearly above the paper's does not reproduce it (a rate clearly
        below it is still "rarer than chance", and the statistic says so)
    C3  homogeneous pairs prefer highly different weights (|difference| 1.0), heterogeneous
        pairs slightly different ones (|difference| 0.5)
    C4  3 targets + 3 robots: targets observed about equal across the modes (2.66, 2.68, 2.59)
    C5  3 targets + 3 robots: free robots learning 0.26 > all-adjust 0.15 > APF 0.10

Verdicts: **reproduced** when every comparison the claim makes holds with its 95 % interval
clear of the boundary, **not reproduced** when at least one is contradicted: its interval
lies on the other side of the boundary (for an ordering: at or below a zero difference, so
identical modes contradict "better than"), **inconclusive** otherwise (or when rows are
missing).
Orderings use seed-paired differences; "about equal" (C4) uses an equivalence margin of
`EQUAL_MARGIN` targets.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import Any

from museum_mj.lab import stats

MODES = ("apf", "all-adjust", "learning")  # the paper's three, which the claims compare
LETTER = {"apf": "P", "all-adjust": "A", "learning": "L"}  # P for pure APF
CHANCE_DRAW = 1 / 3  # two robots that each lock in one of three weights at random
PAPER_EPISODES = 100  # the paper's episodes per group behind its draw rates (24 and 15 of 100)
EQUAL_MARGIN = 0.15  # targets: 5 % of three targets; the paper's spread is 0.09
PAPER = {
    "waste": "learning < all-adjust < APF",
    "draws": {"homogeneous": 0.24, "heterogeneous": 0.15},
    "targets_observed": {"apf": 2.66, "all-adjust": 2.68, "learning": 2.59},
    "free_robots": {"apf": 0.10, "all-adjust": 0.15, "learning": 0.26},
}
CLAIMS = {
    "C1": "waste: learning < all-adjust < APF (1t2r, both groups)",
    "C2": "draws in (1,1) below chance 1/3, heterogeneous < homogeneous",
    "C3": "homogeneous: highly different weights; heterogeneous: slightly different",
    "C4": "3t3r targets observed about equal across modes",
    "C5": "3t3r free robots: learning > all-adjust > APF",
}
REPRODUCED, FAILED, UNSURE = "reproduced", "not reproduced", "inconclusive"

Rows = dict[tuple[str, str, str], dict[int, dict[str, Any]]]


@dataclass(frozen=True)
class Verdict:
    claim: str
    verdict: str
    statistic: str  # the figures behind the verdict, in one line
    short: str = ""  # the key figures in a few characters, for a map cell


def index(rows: list[dict[str, Any]]) -> Rows:
    """(scenario, group, mode) -> {seed: row}."""
    out: Rows = defaultdict(dict)
    for r in rows:
        out[(r["scenario"], r["group"], r["mode"])][r["seed"]] = r
    return out


def _metric(rows: dict[int, dict[str, Any]], key: str) -> dict[int, float]:
    return {s: float(r[key]) for s, r in rows.items() if r.get(key) is not None}


def _combine(parts: list[str]) -> str:
    if not parts:
        return UNSURE
    if FAILED in parts:
        return FAILED
    return REPRODUCED if all(p == REPRODUCED for p in parts) else UNSURE


def _order(d: stats.Interval) -> str:
    """A difference that should be positive: reproduced when its interval lies above 0, not
    reproduced when it lies at or below 0 (no positive difference is plausible, as when two
    modes give identical results seed by seed)."""
    if d.n < 2 or d.high != d.high:  # too few seeds, or no interval (NaN)
        return UNSURE
    return REPRODUCED if d.above(0) else FAILED if d.high <= 0 else UNSURE


def claim_waste(ix: Rows) -> Verdict:
    """Per group: all-adjust - learning > 0 and APF - all-adjust > 0, paired on seeds."""
    parts, text, short = [], [], []
    for group in ("homogeneous", "heterogeneous"):
        got = {m: _metric(ix.get(("1t2r", group, m), {}), "waste_time_s") for m in MODES}
        if not all(got.values()):
            return Verdict("C1", UNSURE, f"1t2r {group}: rows missing")
        means = {m: stats.mean_interval(list(v.values())).estimate for m, v in got.items()}
        d1 = stats.paired_difference(got["all-adjust"], got["learning"])
        d2 = stats.paired_difference(got["apf"], got["all-adjust"])
        parts += [_order(d1), _order(d2)]
        text.append(
            f"{group[:3]}: L {means['learning']:.0f}, A {means['all-adjust']:.0f}, "
            f"P {means['apf']:.0f} s; A-L {d1.text(0)}, P-A {d2.text(0)}"
        )
        short.append("/".join(f"{means[m]:.0f}" for m in ("learning", "all-adjust", "apf")))
    return Verdict("C1", _combine(parts), "; ".join(text), " ".join(short))


def _draws(ix: Rows, group: str) -> tuple[int, int]:
    rows = ix.get(("1t2r", group, "learning"), {})
    decided = [r["draw_11"] for r in rows.values() if r.get("draw_11") is not None]
    return sum(decided), len(decided)


def claim_draws(ix: Rows) -> Verdict:
    parts, text = [], []
    counts = {g: _draws(ix, g) for g in ("homogeneous", "heterogeneous")}
    for group, (k, n) in counts.items():
        if n == 0:
            return Verdict("C2", UNSURE, f"{group}: no episode decided state (1, 1)")
        rate = stats.wilson(k, n)
        p = stats.binomial_p(k, n, CHANCE_DRAW, "less")
        below, above = rate.below(CHANCE_DRAW), rate.above(CHANCE_DRAW)
        parts.append(REPRODUCED if below else FAILED if above else UNSURE)
        paper = round(PAPER["draws"][group] * PAPER_EPISODES)
        gap = stats.rate_difference(k, n, paper, PAPER_EPISODES)  # ours - the paper's sample
        parts.append(FAILED if gap.above(0) else REPRODUCED)  # more draws than it allows
        text.append(
            f"{group[:3]}: {100 * rate.estimate:.0f} % [{100 * rate.low:.0f}, "
            f"{100 * rate.high:.0f}] of {n} (paper {paper} of {PAPER_EPISODES}), "
            f"p(< 1/3) = {p:.3g}, minus the paper's {100 * gap.estimate:+.0f} pp "
            f"[{100 * gap.low:+.0f}, {100 * gap.high:+.0f}]"
        )
    (kh, nh), (ke, ne) = counts["homogeneous"], counts["heterogeneous"]
    diff = stats.rate_difference(kh, nh, ke, ne)
    parts.append(_order(diff))
    text.append(
        f"hom - het {100 * diff.estimate:+.0f} pp [{100 * diff.low:+.0f}, {100 * diff.high:+.0f}]"
    )
    rates = [100 * k / n for k, n in counts.values()]
    return Verdict("C2", _combine(parts), "; ".join(text), "{:.0f}/{:.0f} %".format(*rates))


def claim_difference_size(ix: Rows) -> Verdict:
    """Among pairs that differ in (1, 1): share of |difference| = 1.0 (highly different)."""
    parts, text, short = [], [], []
    for group, want_high in (("homogeneous", True), ("heterogeneous", False)):
        rows = ix.get(("1t2r", group, "learning"), {})
        values = [r.get("weight_difference_11") for r in rows.values()]
        diffs = [abs(d) for d in values if d is not None and d != 0]
        if not diffs:
            return Verdict("C3", UNSURE, f"{group}: no pair with different weights")
        high = sum(d > 0.75 for d in diffs)  # |d| is 0.5 or 1.0 with the paper's weights
        share = stats.wilson(high if want_high else len(diffs) - high, len(diffs))
        parts.append(REPRODUCED if share.above(0.5) else FAILED if share.below(0.5) else UNSURE)
        label = "|d| = 1.0" if want_high else "|d| = 0.5"
        text.append(
            f"{group[:3]}: {label} in {100 * share.estimate:.0f} % "
            f"[{100 * share.low:.0f}, {100 * share.high:.0f}] of {len(diffs)} differing pairs"
        )
        short.append(f"{100 * share.estimate:.0f}")
    return Verdict("C3", _combine(parts), "; ".join(text), "/".join(short) + " %")


def _pooled(ix: Rows, mode: str, key: str) -> dict[tuple[str, int], float]:
    """3t3r values of both groups, keyed by (group, seed) for pairing."""
    out = {}
    for group in ("homogeneous", "heterogeneous"):
        for seed, v in _metric(ix.get(("3t3r", group, mode), {}), key).items():
            out[(group, seed)] = v
    return out


def claim_targets_equal(ix: Rows) -> Verdict:
    got = {m: _pooled(ix, m, "mean_targets_observed") for m in MODES}
    if not all(got.values()):
        return Verdict("C4", UNSURE, "3t3r rows missing")
    means = {m: stats.mean_interval(list(v.values())) for m, v in got.items()}
    parts, text, spread = [], [], 0.0
    for a, b in (("apf", "all-adjust"), ("apf", "learning"), ("all-adjust", "learning")):
        d = stats.paired_difference(got[a], got[b])
        inside = d.low > -EQUAL_MARGIN and d.high < EQUAL_MARGIN
        outside = d.low > EQUAL_MARGIN or d.high < -EQUAL_MARGIN
        parts.append(REPRODUCED if inside else FAILED if outside else UNSURE)
        text.append(f"{LETTER[a]}-{LETTER[b]} {d.text(2)}")
        spread = max(spread, abs(d.estimate))
    head = ", ".join(
        f"{m} {means[m].estimate:.2f} (paper {PAPER['targets_observed'][m]})" for m in means
    )
    stat = f"{head}; {'; '.join(text)}; margin ±{EQUAL_MARGIN}"
    return Verdict("C4", _combine(parts), stat, f"±{spread:.2f}")


def claim_free_robots(ix: Rows) -> Verdict:
    got = {m: _pooled(ix, m, "mean_free_robots") for m in MODES}
    if not all(got.values()):
        return Verdict("C5", UNSURE, "3t3r rows missing")
    means = {m: stats.mean_interval(list(v.values())).estimate for m, v in got.items()}
    d1 = stats.paired_difference(got["learning"], got["all-adjust"])
    d2 = stats.paired_difference(got["all-adjust"], got["apf"])
    head = ", ".join(f"{m} {means[m]:.2f} (paper {PAPER['free_robots'][m]})" for m in means)
    return Verdict(
        "C5",
        _combine([_order(d1), _order(d2)]),
        f"{head}; L-A {d1.text(2)}, A-P {d2.text(2)}",
        "/".join(f"{means[m]:.2f}" for m in ("learning", "all-adjust", "apf")),
    )


def verdicts(rows: list[dict[str, Any]]) -> list[Verdict]:
    """All five claims on the rows of one configuration family (one variant, one backend)."""
    ix = index(rows)
    return [
        claim_waste(ix),
        claim_draws(ix),
        claim_difference_size(ix),
        claim_targets_equal(ix),
        claim_free_robots(ix),
    ]
