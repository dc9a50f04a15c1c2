"""The paper's five claims (museum_mj.lab.claims) on synthetic rows crafted so that each comes
out reproduced, not reproduced and inconclusive; the statistic strings are checked against
figures computed here with numpy and scipy. No simulation: runs in well under a second.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from museum_mj.lab import claims, stats

R, F, U = claims.REPRODUCED, claims.FAILED, claims.UNSURE
GROUPS = ("homogeneous", "heterogeneous")


def row(scenario: str, group: str, mode: str, seed: int, **values) -> dict:
    base = {
        "scenario": scenario,
        "group": group,
        "mode": mode,
        "seed": seed,
        "backend": "kinematic",
        "waste_time_s": 0.0,
        "draw_11": None,
        "weight_difference_11": None,
        "mean_targets_observed": 0.0,
        "mean_free_robots": 0.0,
    }
    base.update(values)
    return base


def verdict(rows: list[dict], claim: str) -> claims.Verdict:
    found = {v.claim: v for v in claims.verdicts(rows)}
    assert list(found) == ["C1", "C2", "C3", "C4", "C5"]
    return found[claim]


def t_interval(values) -> tuple[float, float, float]:
    a = np.asarray(values, dtype=float)
    half = sps.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / np.sqrt(len(a))
    return a.mean(), a.mean() - half, a.mean() + half


def wilson(k: int, n: int) -> tuple[float, float, float]:
    z = sps.norm.ppf(0.975)
    p = k / n
    centre = (k + z * z / 2) / (n + z * z)
    half = z * np.sqrt(n) / (n + z * z) * np.sqrt(p * (1 - p) + z * z / (4 * n))
    return p, max(0.0, centre - half), min(1.0, centre + half)


# C1: waste time, learning < all-adjust < APF in 1t2r, both groups, paired on seeds.


def waste_rows(means: dict[str, float], seeds: int = 30, noise: float = 10.0, seed: int = 0):
    """1t2r rows of every mode and group: a per-seed offset shared by the modes (start poses,
    target paths) plus per-mode noise."""
    rng = np.random.default_rng(seed)
    out = []
    for group in GROUPS:
        shared = rng.normal(0, 80.0, seeds)
        for mode, mean in means.items():
            for s in range(seeds):
                w = mean + shared[s] + rng.normal(0, noise)
                out.append(row("1t2r", group, mode, s, waste_time_s=float(w)))
    return out


def waste_figures(rows, group):
    by = {
        m: {r["seed"]: r["waste_time_s"] for r in rows if r["group"] == group and r["mode"] == m}
        for m in claims.MODES
    }
    seeds = sorted(by["learning"])
    al = t_interval([by["all-adjust"][s] - by["learning"][s] for s in seeds])
    pa = t_interval([by["apf"][s] - by["all-adjust"][s] for s in seeds])
    means = {m: np.mean(list(v.values())) for m, v in by.items()}
    return means, al, pa


def test_c1_clear_ordering_is_reproduced_with_its_figures():
    rows = waste_rows({"learning": 200.0, "all-adjust": 300.0, "apf": 420.0})
    v = verdict(rows, "C1")
    assert v.verdict == R, v.statistic
    for group in GROUPS:
        means, al, pa = waste_figures(rows, group)
        assert al[1] > 0 and pa[1] > 0
        expected = (
            f"{group[:3]}: L {means['learning']:.0f}, A {means['all-adjust']:.0f}, "
            f"P {means['apf']:.0f} s; A-L {al[0]:.0f} [{al[1]:.0f}, {al[2]:.0f}], "
            f"P-A {pa[0]:.0f} [{pa[1]:.0f}, {pa[2]:.0f}]"
        )
        assert expected in v.statistic
    short = [waste_figures(rows, g)[0] for g in GROUPS]
    assert v.short == " ".join(
        "/".join(f"{m[k]:.0f}" for k in ("learning", "all-adjust", "apf")) for m in short
    )


def test_c1_reversed_ordering_is_not_reproduced():
    rows = waste_rows({"learning": 420.0, "all-adjust": 300.0, "apf": 200.0})
    assert verdict(rows, "C1").verdict == F


def test_c1_one_group_reversed_is_not_reproduced():
    rows = [
        r
        for r in waste_rows({"learning": 200.0, "all-adjust": 300.0, "apf": 420.0})
        if r["group"] == "homogeneous"
    ]
    rows += [
        r
        for r in waste_rows({"learning": 300.0, "all-adjust": 200.0, "apf": 420.0}, seed=1)
        if r["group"] == "heterogeneous"
    ]
    assert verdict(rows, "C1").verdict == F


def test_c1_overlapping_noise_is_inconclusive():
    """All-adjust - learning alternates +-50 s around 0; APF - all-adjust is clear."""
    rows = []
    for group in GROUPS:
        for s in range(30):
            base = 300.0 + 7 * s
            rows.append(row("1t2r", group, "learning", s, waste_time_s=base))
            rows.append(row("1t2r", group, "all-adjust", s, waste_time_s=base + (-1) ** s * 50))
            rows.append(row("1t2r", group, "apf", s, waste_time_s=base + 200 + (s % 3)))
    v = verdict(rows, "C1")
    assert v.verdict == U, v.statistic
    assert "A-L 0 [" in v.statistic


def test_c1_is_paired_on_seeds():
    """Per-seed offsets of 80 s hide a 15 s gap from unpaired intervals, not from paired ones."""
    rows = waste_rows({"learning": 200.0, "all-adjust": 215.0, "apf": 230.0}, noise=2.0)
    for group in GROUPS:
        by = {
            m: [r["waste_time_s"] for r in rows if r["group"] == group and r["mode"] == m]
            for m in claims.MODES
        }
        assert t_interval(by["all-adjust"])[1] < t_interval(by["learning"])[2]  # overlap
    assert verdict(rows, "C1").verdict == R


def test_c1_uses_only_common_seeds():
    rows = waste_rows({"learning": 200.0, "all-adjust": 300.0, "apf": 420.0})
    # an all-adjust episode without partners would reverse the ordering if it were pooled
    rows += [
        row("1t2r", g, "all-adjust", 100 + s, waste_time_s=1e5) for g in GROUPS for s in range(3)
    ]
    v = verdict(rows, "C1")
    assert v.verdict == R, v.statistic


def test_c1_missing_mode_or_single_seed_is_inconclusive():
    rows = waste_rows({"learning": 200.0, "all-adjust": 300.0, "apf": 420.0})
    no_apf = [r for r in rows if not (r["group"] == "heterogeneous" and r["mode"] == "apf")]
    v = verdict(no_apf, "C1")
    assert v.verdict == U and v.statistic == "1t2r heterogeneous: rows missing"
    one_seed = [r for r in rows if r["seed"] == 0]
    assert verdict(one_seed, "C1").verdict == U
    assert verdict([], "C1").verdict == U


# C2: draws in state (1, 1) rarer than chance, heterogeneous rarer than homogeneous.


def draw_rows(counts: dict[str, tuple[int, int]], undecided: int = 0) -> list[dict]:
    """Learning rows of 1t2r: k draws among n decided episodes per group, plus undecided ones."""
    out = []
    for group, (k, n) in counts.items():
        for s in range(n):
            draw = s < k
            out.append(
                row(
                    "1t2r",
                    group,
                    "learning",
                    s,
                    draw_11=draw,
                    weight_difference_11=0.0 if draw else 1.0,
                )
            )
        for s in range(n, n + undecided):
            out.append(row("1t2r", group, "learning", s))
    return out


def test_c2_rare_draws_fewer_in_heterogeneous_are_reproduced():
    rows = draw_rows({"homogeneous": (20, 100), "heterogeneous": (5, 100)}, undecided=7)
    v = verdict(rows, "C2")
    assert v.verdict == R, v.statistic
    for group, k in (("homogeneous", 20), ("heterogeneous", 5)):
        p, low, high = wilson(k, 100)
        less = sps.binom.cdf(k, 100, 1 / 3)
        paper = round(100 * claims.PAPER["draws"][group])
        assert (
            f"{group[:3]}: {100 * p:.0f} % [{100 * low:.0f}, {100 * high:.0f}] of 100 "
            f"(paper {paper} of 100), p(< 1/3) = {less:.3g}, minus the paper's "
            f"{k - paper:+.0f} pp ["
        ) in v.statistic
    assert "hom - het +15 pp [" in v.statistic
    assert v.short == "20/5 %"


def test_c2_is_set_against_the_papers_own_sample():
    # 30 % of 1000 is below 1/3, and 30 % - the paper's 24 of 100 is [-4, +14] pp: consistent
    v = verdict(draw_rows({"homogeneous": (300, 1000), "heterogeneous": (100, 1000)}), "C2")
    assert "hom: 30 % [27, 33] of 1000 (paper 24 of 100)" in v.statistic
    assert v.verdict == R, v.statistic
    # 35 % of 600 cannot be told from chance, but the paper's 24 of 100 lies clearly below
    # it: not reproduced rather than inconclusive
    v = verdict(draw_rows({"homogeneous": (210, 600), "heterogeneous": (10, 600)}), "C2")
    diff = stats.rate_difference(210, 600, 24, 100)
    assert diff.low > 0 and wilson(210, 600)[1] < 1 / 3 < wilson(210, 600)[2]
    assert v.verdict == F, v.statistic
    assert (
        f"minus the paper's +11 pp [{100 * diff.low:+.0f}, {100 * diff.high:+.0f}]" in v.statistic
    )


def test_c2_two_of_forty_is_below_chance():
    rows = draw_rows({"homogeneous": (2, 40), "heterogeneous": (2, 40)})
    v = verdict(rows, "C2")
    assert v.verdict == U, v.statistic  # both below chance, but no difference between groups
    assert "hom: 5 % [1, 17] of 40" in v.statistic
    assert "het: 5 % [1, 17] of 40" in v.statistic


def test_c2_draws_above_chance_are_not_reproduced():
    rows = draw_rows({"homogeneous": (30, 40), "heterogeneous": (2, 40)})
    v = verdict(rows, "C2")
    assert v.verdict == F, v.statistic
    assert "hom: 75 % [" in v.statistic


def test_c2_heterogeneous_drawing_more_is_not_reproduced():
    rows = draw_rows({"homogeneous": (5, 100), "heterogeneous": (20, 100)})
    v = verdict(rows, "C2")
    assert v.verdict == F, v.statistic
    assert "hom - het -15 pp [" in v.statistic


def test_c2_close_rates_are_inconclusive_and_no_decision_is_inconclusive():
    v = verdict(draw_rows({"homogeneous": (10, 100), "heterogeneous": (8, 100)}), "C2")
    assert v.verdict == U, v.statistic
    v = verdict(draw_rows({"homogeneous": (0, 0), "heterogeneous": (2, 40)}, undecided=5), "C2")
    assert v.verdict == U
    assert v.statistic == "homogeneous: no episode decided state (1, 1)"


def test_c2_ignores_other_scenarios_and_modes():
    rows = draw_rows({"homogeneous": (20, 100), "heterogeneous": (5, 100)})
    rows += [row("3t3r", "homogeneous", "learning", s, draw_11=True) for s in range(100)]
    rows += [row("1t2r", "homogeneous", "apf", s, draw_11=True) for s in range(100)]
    assert verdict(rows, "C2").verdict == R


# C3: homogeneous pairs |difference| 1.0, heterogeneous 0.5.


def difference_rows(differences: dict[str, list[float]]) -> list[dict]:
    return [
        row("1t2r", group, "learning", s, weight_difference_11=d, draw_11=d == 0)
        for group, values in differences.items()
        for s, d in enumerate(values)
    ]


def test_c3_high_for_homogeneous_slight_for_heterogeneous_is_reproduced():
    hom = [1.0] * 13 + [-1.0] * 12 + [0.5] * 5 + [0.0] * 6  # draws (0.0) are left out
    het = [0.5] * 14 + [-0.5] * 10 + [1.0] * 6 + [None] * 3
    v = verdict(difference_rows({"homogeneous": hom, "heterogeneous": het}), "C3")
    assert v.verdict == R, v.statistic
    p, low, high = wilson(25, 30)
    assert f"hom: |d| = 1.0 in 83 % [{100 * low:.0f}, {100 * high:.0f}] of 30 differing pairs" in (
        v.statistic
    )
    p, low, high = wilson(24, 30)
    assert f"het: |d| = 0.5 in 80 % [{100 * low:.0f}, {100 * high:.0f}] of 30 differing pairs" in (
        v.statistic
    )
    assert v.short == "83/80 %"


def test_c3_reversed_sizes_are_not_reproduced():
    hom = [0.5] * 25 + [1.0] * 5
    het = [0.5] * 25 + [1.0] * 5
    v = verdict(difference_rows({"homogeneous": hom, "heterogeneous": het}), "C3")
    assert v.verdict == F, v.statistic  # homogeneous pairs mostly slightly different


def test_c3_even_split_is_inconclusive_and_no_difference_is_inconclusive():
    even = [1.0, 0.5] * 10
    v = verdict(difference_rows({"homogeneous": even, "heterogeneous": [0.5] * 30}), "C3")
    assert v.verdict == U, v.statistic
    v = verdict(difference_rows({"homogeneous": [0.0] * 5, "heterogeneous": [0.5] * 30}), "C3")
    assert v.verdict == U
    assert v.statistic == "homogeneous: no pair with different weights"


# C4: 3t3r targets observed about equal; C5: 3t3r free robots learning > all-adjust > APF.


def coop_rows(key: str, means: dict[str, float], seeds: int = 20, noise: float = 0.02):
    rng = np.random.default_rng(3)
    out = []
    for group in GROUPS:
        shared = rng.normal(0, 0.2, seeds)
        for mode, mean in means.items():
            for s in range(seeds):
                value = float(mean + shared[s] + rng.normal(0, noise))
                out.append(row("3t3r", group, mode, s, **{key: value}))
    return out


def pooled_difference(rows, key, a, b):
    by = {m: {(r["group"], r["seed"]): r[key] for r in rows if r["mode"] == m} for m in (a, b)}
    return t_interval([by[a][k] - by[b][k] for k in sorted(by[a])])


def test_c4_equal_within_margin_is_reproduced_with_its_figures():
    means = {"apf": 2.60, "all-adjust": 2.62, "learning": 2.58}
    rows = coop_rows("mean_targets_observed", means)
    v = verdict(rows, "C4")
    assert v.verdict == R, v.statistic
    for a, b, label in (("apf", "all-adjust", "P-A"), ("apf", "learning", "P-L")):
        d, low, high = pooled_difference(rows, "mean_targets_observed", a, b)
        assert f"{label} {d:.2f} [{low:.2f}, {high:.2f}]" in v.statistic
        assert low > -claims.EQUAL_MARGIN and high < claims.EQUAL_MARGIN
    got = np.mean([r["mean_targets_observed"] for r in rows if r["mode"] == "apf"])
    assert f"apf {got:.2f} (paper 2.66)" in v.statistic
    assert v.statistic.endswith(f"margin ±{claims.EQUAL_MARGIN}")


def test_c4_far_apart_is_not_reproduced():
    rows = coop_rows("mean_targets_observed", {"apf": 2.6, "all-adjust": 2.6, "learning": 2.0})
    v = verdict(rows, "C4")
    assert v.verdict == F, v.statistic
    assert v.short.startswith("±0.6")


def test_c4_difference_at_the_margin_is_inconclusive():
    margin = claims.EQUAL_MARGIN
    rows = coop_rows(
        "mean_targets_observed", {"apf": 2.6, "all-adjust": 2.6, "learning": 2.6 - margin}
    )
    assert verdict(rows, "C4").verdict == U


@pytest.mark.parametrize(("gap", "expected"), [(0.08, R), (0.25, F)])
def test_c4_margin_is_a_sixth_of_a_target(gap, expected):
    """The docstring's margin: 0.15 targets (5 % of three); 0.08 is equal, 0.25 is not."""
    rows = coop_rows(
        "mean_targets_observed", {"apf": 2.6, "all-adjust": 2.6, "learning": 2.6 - gap}, noise=0.01
    )
    assert verdict(rows, "C4").verdict == expected


def test_c4_and_c5_without_3t3r_rows_are_inconclusive():
    rows = coop_rows("mean_free_robots", {"apf": 0.1, "all-adjust": 0.15})
    assert verdict(rows, "C4").verdict == U
    v = verdict(rows, "C5")
    assert v.verdict == U and v.statistic == "3t3r rows missing"


def test_c5_paper_ordering_is_reproduced_with_its_figures():
    rows = coop_rows("mean_free_robots", {"apf": 0.10, "all-adjust": 0.15, "learning": 0.26})
    v = verdict(rows, "C5")
    assert v.verdict == R, v.statistic
    la = pooled_difference(rows, "mean_free_robots", "learning", "all-adjust")
    ap = pooled_difference(rows, "mean_free_robots", "all-adjust", "apf")
    assert f"L-A {la[0]:.2f} [{la[1]:.2f}, {la[2]:.2f}], A-P {ap[0]:.2f} [{ap[1]:.2f}, " in (
        v.statistic
    )
    assert la[0] == pytest.approx(0.11, abs=0.01)
    means = {
        m: np.mean([r["mean_free_robots"] for r in rows if r["mode"] == m]) for m in claims.MODES
    }
    assert v.short == "/".join(f"{means[m]:.2f}" for m in ("learning", "all-adjust", "apf"))


def test_c5_reversed_is_not_reproduced_and_tie_is_inconclusive():
    rows = coop_rows("mean_free_robots", {"apf": 0.26, "all-adjust": 0.15, "learning": 0.10})
    assert verdict(rows, "C5").verdict == F
    rows = coop_rows(
        "mean_free_robots", {"apf": 0.10, "all-adjust": 0.15, "learning": 0.15}, noise=0.05
    )
    assert verdict(rows, "C5").verdict == U


def test_c5_pairs_on_group_and_seed():
    """Seeds repeat across groups: pairing on the seed alone would mix the groups' offsets."""
    rows = coop_rows("mean_free_robots", {"apf": 0.10, "all-adjust": 0.15, "learning": 0.26})
    for r in rows:
        if r["group"] == "heterogeneous":
            r["mean_free_robots"] += 1.0  # both groups keep learning > all-adjust > APF
    v = verdict(rows, "C5")
    assert v.verdict == R, v.statistic


def test_identical_modes_contradict_an_ordering():
    """All-adjust equal to APF seed by seed (a [0, 0] interval) is not 'all-adjust < APF'."""
    rows = coop_rows("mean_free_robots", {"apf": 0.10, "all-adjust": 0.15, "learning": 0.26})
    by_seed = {(r["group"], r["seed"]): r for r in rows if r["mode"] == "apf"}
    for r in rows:
        if r["mode"] == "all-adjust":
            r["mean_free_robots"] = by_seed[(r["group"], r["seed"])]["mean_free_robots"]
    v = verdict(rows, "C5")
    assert v.verdict == F, v.statistic
    assert "A-P 0.00 [0.00, 0.00]" in v.statistic
