"""The paper's figures regenerated from sweep rows, beside the paper's numbers.

Every figure is written atomically (`museum_mj.atomic`). Error bars are 95 % confidence
intervals over episodes (Student t); draw rates carry Wilson intervals. The metrics drawn are
found in `museum_mj.metric_table` by where the paper reports them (`Metric.paper`): Figure 3's
waste time and the 3 + 3 table's measures.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from museum_mj import metric_table
from museum_mj.atomic import atomic_path
from museum_mj.lab import stats
from museum_mj.lab.claims import CHANCE_DRAW, PAPER

GROUPS = ("homogeneous", "heterogeneous")
LEARNING_WINDOW_NOTE = "the episode: weight in force (top), mean value at the window's end (bottom)"


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, path: Path, dpi: int = 120) -> None:
    """Save and close a figure through a temporary file and a rename."""
    plt = _pyplot()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    plt.close(fig)


def _values(rows: list[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if r.get(key) is not None]


def waste_figure(
    cells: dict[tuple[str, str, str], list[dict[str, Any]]],
    modes: list[str],
    backends: list[str],
    path: Path,
    title: str,
) -> None:
    """Figure 3: mean waste time per mode, 1 target + 2 robots, per group and backend.

    cells: (group, mode, backend) -> rows.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(GROUPS) * len(backends), 3.8))
    labels = [f"{g}\n{b}" for g in GROUPS for b in backends]
    x = np.arange(len(labels))
    width = 0.8 / max(len(modes), 1)
    (waste,) = [m.key for m in metric_table.paper_metrics() if m.paper == "Figure 3"]
    for i, mode in enumerate(modes):
        est = [
            stats.mean_interval(_values(cells.get((g, mode, b), []), waste))
            for g in GROUPS
            for b in backends
        ]
        means = [e.estimate for e in est]
        errs = [0 if np.isnan(e.half_width) else e.half_width for e in est]
        ax.bar(
            x + (i - (len(modes) - 1) / 2) * width,
            means,
            width,
            yerr=errs,
            capsize=3,
            label=mode,
            color=f"C{i}",
        )
    ax.set_xticks(x, labels)
    ax.set_ylabel("waste time [s of 640 s]")
    ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), title="mode", frameon=False)
    fig.text(
        0.01,
        -0.02,
        "Bars: mean over episodes; error bars: 95 % CI. Paper (Fig. 3): "
        "learning < all-adjust < APF.",
        fontsize=8,
        ha="left",
        va="top",
    )
    save(fig, path)


def draws_figure(
    cells: dict[tuple[str, str], list[dict[str, Any]]], backends: list[str], path: Path, title: str
) -> None:
    """Figures 4 and 5: robot 0's minus robot 1's learned weight in state (1, 1), per group.

    Each bar is the share of episodes with that difference, its error bar the share's Wilson
    95 % interval (the bar at 0 is the draw rate); the paper's draw rates and chance marked.

    cells: (group, backend) -> rows of the learning mode, 1 target + 2 robots.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(GROUPS), figsize=(11, 3.8), squeeze=False, sharey=True)
    values = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    for ax, group in zip(axes[0], GROUPS, strict=True):
        width = 0.8 / max(len(backends), 1)
        for i, backend in enumerate(backends):
            diffs = _values(cells.get((group, backend), []), "weight_difference_11")
            if not diffs:
                continue
            rates = [stats.wilson(int(np.isclose(diffs, v).sum()), len(diffs)) for v in values]
            draw = rates[2]
            ax.bar(
                np.arange(5) + (i - (len(backends) - 1) / 2) * width,
                [r.estimate for r in rates],
                width,
                yerr=[
                    [r.estimate - r.low for r in rates],
                    [r.high - r.estimate for r in rates],
                ],
                capsize=3,
                ecolor="0.2",
                color=f"C{i}",
                label=f"{backend}: draws {100 * draw.estimate:.0f} % "
                f"[{100 * draw.low:.0f}, {100 * draw.high:.0f}], n = {len(diffs)}",
            )
        paper = PAPER["draws"][group]
        ax.plot(
            [1.6, 2.4],
            [paper, paper],
            color="k",
            linewidth=2,
            label=f"paper: draws {100 * paper:.0f} %",
        )
        ax.plot([1.6, 2.4], [CHANCE_DRAW] * 2, color="grey", linestyle=":", label="chance 1/3")
        ax.set_xticks(np.arange(5), [f"{v:+.1f}" for v in values])
        ax.set_xlabel("learned weight in (1, 1): robot 0 - robot 1")
        ax.set_title(group)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize=8, frameon=False)
    axes[0, 0].set_ylabel("share of episodes")
    fig.suptitle(f"{title}\nerror bars: Wilson 95 % intervals; the bars at +0.0 are the draw rates")
    fig.subplots_adjust(top=0.8)  # room for the two-line title; the legends hang below
    save(fig, path)


def cooperation_figure(
    cells: dict[tuple[str, str], list[dict[str, Any]]],
    modes: list[str],
    backends: list[str],
    path: Path,
    title: str,
) -> None:
    """3 targets + 3 robots: the measures of the paper's 3 + 3 table (targets observed and
    free robots) per mode (both groups pooled), 95 % CIs, the paper's values
    (`claims.PAPER[metric name]`) marked."""
    plt = _pyplot()
    table = [m for m in metric_table.paper_metrics() if m.paper == "3t3r table"]
    fig, axes = plt.subplots(1, len(table), figsize=(5 * len(table), 3.6), squeeze=False)
    for ax, m in zip(axes[0], table, strict=True):
        key, label, paper_key = m.key, m.label, m.name
        x = np.arange(len(modes))
        width = 0.8 / (len(backends) + 1)
        for i, backend in enumerate(backends):
            est = [stats.mean_interval(_values(cells.get((m, backend), []), key)) for m in modes]
            ax.bar(
                x + i * width,
                [e.estimate for e in est],
                width,
                yerr=[0 if np.isnan(e.half_width) else e.half_width for e in est],
                capsize=3,
                color=f"C{i}",
                label=backend,
            )
        paper = [PAPER[paper_key].get(m, np.nan) for m in modes]
        ax.bar(x + len(backends) * width, paper, width, color="k", alpha=0.35, label="paper")
        ax.set_xticks(x + width * len(backends) / 2, modes)
        ax.set_ylabel(label)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save(fig, path)


def plot_trace(weight_trace: np.ndarray, control_dt: float, title: str, path: Path) -> None:
    """Each robot's attraction weight over an episode, (steps, R), as a figure at `path`."""
    plt = _pyplot()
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
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(f"attraction weight over time: {title}")
    fig.tight_layout()
    save(fig, path, dpi=110)


def learning_curves_figure(
    cells: dict[tuple[str, str], list[dict[str, Any]]],
    backends: list[str],
    path: Path,
    title: str,
    actions: tuple[float, ...] = (0.5, 1.0, 1.5),
) -> bool:
    """Learning curves the paper never showed, from the learner's `trace_11` in each row:
    the share of each weight in force in state (1, 1) per window of the episode, and the
    mean value of (1, 1)'s actions at each window's end, as means over episodes with their
    95 % intervals (Student t, shaded). Weights differ in colour and marker, backends in line
    style, so curves that coincide (equal values) stay visible.

    cells: (group, backend) -> learning rows of 1 target + 2 robots. False if no traces.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(2, len(GROUPS), figsize=(11, 6.6), sharex=True, squeeze=False)
    drawn = False
    styles = ("-", "--", ":")
    markers = ("o", "s", "^", "D", "v")
    for col, group in enumerate(GROUPS):
        for b, backend in enumerate(backends):
            traces = [r["trace_11"] for r in cells.get((group, backend), []) if r.get("trace_11")]
            traces = [t for t in traces if t["action_counts"]]
            if not traces:
                continue
            drawn = True
            window = traces[0]["window_steps"]
            n = min(len(t["action_counts"]) for t in traces)
            counts = np.array([np.asarray(t["action_counts"][:n], float) for t in traces])
            totals = counts.sum(axis=2, keepdims=True)
            with np.errstate(invalid="ignore", divide="ignore"):
                share = np.where(totals > 0, counts / totals, np.nan)  # (episodes, n, A)
            values = np.array([np.asarray(t["values"][:n], float) for t in traces])
            dt = cells[(group, backend)][0]["control_dt"]
            time = (np.arange(n) + 1) * window * dt
            for a, weight in enumerate(actions[: share.shape[2]]):
                style = dict(
                    color=f"C{a}",
                    linestyle=styles[b % len(styles)],
                    marker=markers[a % len(markers)],
                    markersize=4,
                    markevery=(a, len(actions)),  # staggered: coinciding curves stay apart
                    linewidth=1.2,
                )
                label = f"weight {weight} ({backend}, {len(traces)} episodes)"
                for row, per_episode in ((0, share[:, :, a]), (1, values[:, :, a])):
                    mean, low, high = _band(per_episode)
                    axes[row, col].plot(time, mean, label=label, **style)
                    axes[row, col].fill_between(
                        time, low, high, color=f"C{a}", alpha=0.15, linewidth=0
                    )
        axes[0, col].set_title(f"1 target + 2 robots, {group}")
        axes[0, col].set_ylabel("share of (1, 1) robot-steps")
        axes[1, col].set_ylabel("mean value of (1, 1)'s actions")
        axes[1, col].set_xlabel("episode time [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="upper center",
            ncol=len(backends) or 1,
            fontsize=8,
            frameon=False,
            bbox_to_anchor=(0.5, 0.0),
        )
    fig.suptitle(
        f"{title}\nper window of {LEARNING_WINDOW_NOTE}; shaded: 95 % interval over episodes",
        fontsize=11,
    )
    fig.tight_layout()
    if drawn:
        save(fig, path)
    else:
        _pyplot().close(fig)
    return drawn


def _band(per_episode: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over episodes and its 95 % t interval for each column of (episodes, windows);
    NaN entries (a window in which the state never occurred) are left out."""
    cols = [stats.mean_interval(c[np.isfinite(c)]) for c in per_episode.T]
    mean = np.array([c.estimate for c in cols])
    low = np.array([c.low if np.isfinite(c.low) else c.estimate for c in cols])
    high = np.array([c.high if np.isfinite(c.high) else c.estimate for c in cols])
    return mean, low, high
