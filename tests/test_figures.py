"""The learning curves and the weight-difference figure draw their intervals
(`museum_mj.lab.figures`), on synthetic learner rows whose spread is known."""

from __future__ import annotations

import numpy as np
import pytest

from museum_mj.lab import figures


@pytest.fixture
def drawn(monkeypatch) -> list:
    """The figures `figures.save` is handed, kept open for inspection."""
    kept: list = []
    monkeypatch.setattr(figures, "save", lambda fig, path, dpi=120: kept.append(fig))
    yield kept
    import matplotlib.pyplot as plt

    for fig in kept:
        plt.close(fig)


def learner_rows(group: str, backend: str, n: int = 12) -> list[dict]:
    rng = np.random.default_rng(3)
    rows = []
    for seed in range(n):
        counts = rng.integers(0, 20, size=(6, 3)).tolist()
        values = (10 - np.arange(6)[:, None] * np.ones(3) + rng.normal(0, 1, (6, 1))).tolist()
        rows.append(
            {
                "group": group,
                "backend": backend,
                "seed": seed,
                "control_dt": 0.032,
                "weight_difference_11": float(rng.choice([-1.0, -0.5, 0.0, 0.5, 1.0])),
                "trace_11": {"window_steps": 100, "action_counts": counts, "values": values},
            }
        )
    return rows


def cells() -> dict:
    return {(g, b): learner_rows(g, b) for g in figures.GROUPS for b in ("kinematic", "mujoco")}


def test_learning_curves_have_a_band_per_line_and_distinct_lines(drawn, tmp_path):
    assert figures.learning_curves_figure(cells(), ["kinematic", "mujoco"], tmp_path / "l.png", "t")
    (fig,) = drawn
    for ax in fig.axes:
        lines, bands = ax.get_lines(), ax.collections
        assert len(lines) == 6 and len(bands) == 6  # 3 weights x 2 backends, each with a band
        looks = {(ln.get_color(), ln.get_linestyle(), ln.get_marker()) for ln in lines}
        assert len(looks) == 6
        for line, band in zip(lines, bands, strict=True):
            low, high = band.get_paths()[0].vertices[:, 1].min(), line.get_ydata().min()
            assert low < high  # the band reaches below the mean: a real spread is drawn


def test_weight_difference_bars_carry_wilson_error_bars(drawn, tmp_path):
    figures.draws_figure(cells(), ["kinematic", "mujoco"], tmp_path / "w.png", "t")
    (fig,) = drawn
    for ax in fig.axes:
        bars = [c for c in ax.containers if hasattr(c, "patches")]
        errors = [c for c in ax.containers if c.__class__.__name__ == "ErrorbarContainer"]
        assert len(bars) == 2 and len(errors) == 2  # one set of bars per backend, each with errors
        for err in errors:
            segments = err.lines[2][0].get_segments()
            assert len(segments) == 5 and all(s[1, 1] > s[0, 1] for s in segments)
