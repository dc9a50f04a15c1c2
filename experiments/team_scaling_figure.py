"""The team-scaling study's figure: Parker's metric A and the free robots against the
robot/target ratio and against the sensing coverage, the three modes, on the twin.

    python experiments/team_scaling_figure.py experiments/results/team_scaling [--out PNG]

Reads a sweep folder of `experiments/team_scaling.toml` (its results.jsonl and configs.json)
and draws a 2 x 2 figure (team_scaling.png in the folder by default):

- rows: the targets observed fraction (Parker's metric A: the mean over steps of the targets
  within range of some robot, over all targets) and the free robots per robot (the mean
  number of robots observing no target, over the team's size, so teams of any size share
  one axis);
- left: against the robot/target ratio R/T, the configurations whose sensing coverage lies
  in the paper's band (9.8 % for 1t2r to 19.6 %), modes side by side;
- right: against the sensing coverage R * pi * range^2 / area (log axis), every
  configuration, the marker giving the ratio;
- each point is a configuration's mean over episodes with its 95 % t interval; the paper's
  set-ups, 1t2r and 3t3r in its 4 m museum, are ringed and labelled, and the paper's own 3t3r
  figures (targets observed 2.66, 2.68, 2.59 of 3; free robots 0.10, 0.15, 0.26 of 3; it
  gives neither for 1t2r) are stars at that configuration's place.

Each configuration's robots, targets, museum and range come from configs.json (the resolved
scenario of each fingerprint), never from the preset's name.
"""

from __future__ import annotations

import json
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from museum_mj.lab.claims import PAPER  # noqa: E402
from museum_mj.lab.cli import Parser, UsageError, cli_main, writing  # noqa: E402
from museum_mj.lab.figures import save  # noqa: E402
from museum_mj.lab.stats import mean_interval  # noqa: E402

MODES = ("apf", "all-adjust", "learning")
COLOURS = {"apf": "tab:blue", "all-adjust": "tab:orange", "learning": "tab:green"}
RATIO_MARKERS = {0.5: "v", 1.0: "o", 2.0: "^"}
# sensing coverage of 2 robots (1t2r) and of 4 robots in the paper's 4 m square, 0.5 m range
PAPER_BAND = (2 * math.pi * 0.25 / 16, 4 * math.pi * 0.25 / 16)
PAPER_SETUPS = {"1t2r": (1, 2), "3t3r": (3, 3)}
PANELS = (
    ("targets_observed_fraction", "targets observed fraction (Parker's A)"),
    ("free_per_robot", "free robots per robot"),
)


def coverage(resolved: dict[str, Any]) -> float:
    """R * pi * range^2 / floor area of a resolved scenario (a square of `arena_size`
    unless it names another museum with a width and depth)."""
    arena = resolved.get("arena") or {}
    side = resolved["arena_size"]
    area = arena.get("width", side) * arena.get("depth", side)
    return len(resolved["robots"]) * math.pi * resolved["sensing_range"] ** 2 / area


def points(folder: Path) -> list[dict[str, Any]]:
    """One point per (configuration, mode): ratio, coverage, whether it is a paper set-up,
    and each panel's mean with its 95 % interval over the episodes."""
    configs = json.loads((folder / "configs.json").read_text(encoding="utf-8"))
    rows: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    with (folder / "results.jsonl").open(encoding="utf-8") as f:
        for line in f:
            row = json.loads(line)
            if row.get("backend") == "kinematic":
                rows[(row["fingerprint"], row["mode"])].append(row)
    out = []
    for (fp, mode), group in sorted(rows.items()):
        resolved = configs[fp]["resolved"]
        n_robots, n_targets = len(resolved["robots"]), resolved["n_targets"]
        values = {
            "targets_observed_fraction": [r["targets_observed_fraction"] for r in group],
            "free_per_robot": [r["mean_free_robots"] / n_robots for r in group],
        }
        square = "arena" not in resolved and resolved["arena_size"] == 4.0
        setup = next(
            (n for n, (t, r) in PAPER_SETUPS.items() if (t, r) == (n_targets, n_robots)), None
        )
        out.append({
            "mode": mode,
            "ratio": n_robots / n_targets,
            "coverage": coverage(resolved),
            "team": f"{n_targets}t{n_robots}r",
            "paper_setup": setup if square and resolved["sensing_range"] == 0.5 else None,
            **{key: mean_interval(v) for key, v in values.items()},
        })  # fmt: skip
    return out


def _in_band(p: dict[str, Any]) -> bool:
    """The point's sensing coverage lies in the paper's band."""
    return PAPER_BAND[0] - 1e-9 <= p["coverage"] <= PAPER_BAND[1] + 1e-9


def paper_values(key: str, mode: str) -> float:
    """The paper's 3t3r figure for a panel, on the panel's scale."""
    if key == "targets_observed_fraction":
        return PAPER["targets_observed"][mode] / 3
    return PAPER["free_robots"][mode] / 3


def draw(pts: list[dict[str, Any]], out: Path) -> None:
    """The 2 x 2 figure as a PNG at `out`."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharey="row")
    offsets = {m: (i - 1) * 0.09 for i, m in enumerate(MODES)}  # modes side by side
    widen = {m: 1.06 ** (i - 1) for i, m in enumerate(MODES)}  # the same on the log axis
    band = sorted({round(p["coverage"], 6) for p in pts if _in_band(p)})
    for row, (key, label) in enumerate(PANELS):
        left, right = axes[row]
        for p in pts:
            iv = p[key]
            err = [[iv.estimate - iv.low], [iv.high - iv.estimate]] if iv.n > 1 else None
            style = {"color": COLOURS[p["mode"]], "capsize": 2, "markersize": 5,
                     "marker": RATIO_MARKERS.get(p["ratio"], "s"), "linestyle": "none"}  # fmt: skip
            xr = p["coverage"] * widen[p["mode"]]
            right.errorbar(xr, iv.estimate, yerr=err, **style)
            xl = None
            if _in_band(p):  # each coverage of the band a little apart within a mode
                spread = band.index(round(p["coverage"], 6)) - (len(band) - 1) / 2
                xl = math.log2(p["ratio"]) + offsets[p["mode"]] + 0.025 * spread
                left.errorbar(xl, iv.estimate, yerr=err, **style)
            if p["paper_setup"]:
                ring = {"s": 150, "facecolors": "none", "edgecolors": "black", "zorder": 3}
                right.scatter(xr, iv.estimate, **ring)
                if p["mode"] == MODES[-1]:  # one label per set-up
                    right.annotate(p["paper_setup"], (xr, iv.estimate), fontsize=7,
                                   xytext=(6, 6), textcoords="offset points")  # fmt: skip
                if xl is not None:
                    left.scatter(xl, iv.estimate, **ring)
                if p["paper_setup"] == "3t3r":
                    star = {"marker": "*", "s": 140, "color": COLOURS[p["mode"]],
                            "edgecolors": "black", "zorder": 4}  # fmt: skip
                    paper = paper_values(key, p["mode"])
                    right.scatter(xr, paper, **star)
                    if xl is not None:
                        left.scatter(xl, paper, **star)
        left.set_ylabel(label)
        left.set_ylim(-0.03, 1.03)  # both are fractions; short runs' intervals are clipped
        right.set_xscale("log")
        left.set_xticks([-1, 0, 1], ["1/2", "1", "2"])
        for ax in (left, right):
            ax.grid(alpha=0.3)
    axes[1, 0].set_xlabel(
        f"robots / targets (coverage {PAPER_BAND[0]:.1%} to {PAPER_BAND[1]:.1%}, as the paper's)"
    )
    axes[1, 1].set_xlabel("sensing coverage R * pi * range^2 / area")
    handles = [plt.Line2D([], [], color=COLOURS[m], marker="o", linestyle="none", label=m)
               for m in MODES]  # fmt: skip
    handles += [plt.Line2D([], [], color="grey", marker=mk, linestyle="none", label=f"R/T {r:g}")
                for r, mk in RATIO_MARKERS.items()]  # fmt: skip
    handles += [
        plt.Line2D([], [], color="black", marker="o", markerfacecolor="none", markersize=10,
                   linestyle="none", label="paper's set-up (4 m, 0.5 m)"),
        plt.Line2D([], [], color="grey", marker="*", markersize=10, markeredgecolor="black",
                   linestyle="none", label="paper's 3t3r figure"),
    ]  # fmt: skip
    fig.suptitle("Teams of any size on the kinematic twin (means, 95 % intervals)", y=0.99)
    fig.legend(handles=handles, loc="upper center", ncol=4, fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, 0.955))  # fmt: skip
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    save(fig, out)


def main(argv: list[str] | None = None) -> int:
    """Draw the figure of a sweep folder; bad input is one line on stderr and exit 2."""

    def body() -> int:
        parser = Parser(prog="team_scaling_figure.py", description=__doc__.split("\n")[0])
        parser.add_argument("folder", type=Path, help="a sweep folder of team_scaling.toml")
        parser.add_argument("--out", type=Path, help="PNG (default FOLDER/team_scaling.png)")
        args = parser.parse_args(argv)
        for name in ("results.jsonl", "configs.json"):
            if not (args.folder / name).is_file():
                raise UsageError(f"folder: {args.folder / name} not found (run the sweep first)")
        try:
            pts = points(args.folder)
        except (KeyError, ValueError, TypeError) as err:
            raise UsageError(f"folder: {args.folder} has rows it cannot read: {err!r}") from None
        if not pts:
            raise UsageError(f"folder: {args.folder} has no kinematic rows")
        out = args.out or args.folder / "team_scaling.png"
        with writing(out):
            draw(pts, out)
        print(out)
        return 0

    return cli_main("team_scaling_figure", body)


if __name__ == "__main__":
    sys.exit(main())
