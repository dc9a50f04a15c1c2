"""What every bench section shares: the machine it ran on, and the paper grid's estimated
wall time from a backend's rates (`python -m museum_mj.bench`, `museum_mj.lab.bench`)."""

from __future__ import annotations

import os
import platform
from typing import Any

import numpy as np

PAPER_EPISODES = 100
PAPER_STEPS = 20000
PAPER_CONFIGS_PER_SCENARIO = 6  # 3 modes x 2 groups


def machine() -> dict[str, Any]:
    """The machine's CPU, cores, Python, platform, MuJoCo, NumPy and GL backend, as every
    bench JSON records them."""
    import mujoco

    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "gl": os.environ.get("MUJOCO_GL"),
    }


def paper_grid_minutes(rate_3t3r: float, rate_1t2r: float) -> float:
    """Estimated minutes of the paper's grid from the episode-steps/s of both scenarios."""
    per_scenario = PAPER_CONFIGS_PER_SCENARIO * PAPER_EPISODES * PAPER_STEPS
    return per_scenario * (1 / rate_3t3r + 1 / rate_1t2r) / 60
