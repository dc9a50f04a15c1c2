"""The paper's measures, per episode, accumulated step by step for a batch.

- waste time: control steps (and seconds) during which two or more robots observe the same
  target, i.e. have it within sensing range (the paper's Figure 3);
- targets observed: mean over steps of the number of targets within range of at least one
  robot (Parker's metric A), and that mean as a fraction of all targets;
- free robots: mean over steps of the number of robots with no target within sensing range.
  The paper: "in the learning mode, 0.26 robots are free (no need for tracking) and they can
  search targets in the environment", "large average free robot number means high level
  cooperation": a free robot is one that tracks no target and so searches;
- unneeded robots: mean over steps of the robots not needed to keep the currently observed
  targets observed: robots minus the size of the smallest set of robots that still observes
  all of them (a minimum set cover, solved exactly by enumerating robot subsets). A robot
  sharing a target that another robot also observes is unneeded but not free, so
  unneeded >= free at every step. (This set-cover figure was once reported as "free
  robots".)
- learned weights (the paper's Figures 4 and 5) come from the learner, see `episode.py`.

Observation is ground truth (the same geometry the sensor uses), computed from readings.
"""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np

from museum_mj.sim.sensing import Readings


@cache
def _subsets(n_robots: int) -> tuple[np.ndarray, np.ndarray]:
    """All robot subsets as (S, R) bool, and their sizes (S,)."""
    masks = np.array(list(itertools.product([False, True], repeat=n_robots)), dtype=bool)
    return masks, masks.sum(axis=1)


def minimum_cover_size(coverage: np.ndarray) -> np.ndarray:
    """Smallest number of robots that observe every observed target.

    Args:
        coverage: (E, R, M) bool, robot r observes target m.
    Returns:
        (E,) int; 0 when no target is observed.
    """
    masks, sizes = _subsets(coverage.shape[1])
    covered = np.einsum("sr,erm->esm", masks.astype(np.int64), coverage.astype(np.int64)) > 0
    observed = coverage.any(axis=1)  # (E, M)
    complete = (covered | ~observed[:, None, :]).all(axis=-1)  # (E, S)
    return np.where(complete, sizes[None, :], coverage.shape[1] + 1).min(axis=1)


def free_robots(coverage: np.ndarray) -> np.ndarray:
    """(E,) int: robots that observe no target, from (E, R, M) bool coverage."""
    return (~coverage.any(axis=-1)).sum(axis=-1)


class EpisodeMetrics:
    """Running sums of the per-step measures of E episodes."""

    def __init__(self, n_episodes: int, n_robots: int, n_targets: int, control_dt: float):
        self.n_robots, self.n_targets, self.control_dt = n_robots, n_targets, control_dt
        self.steps = 0
        self.waste_steps = np.zeros(n_episodes, dtype=np.int64)
        self.targets_observed_sum = np.zeros(n_episodes)
        self.free_robots_sum = np.zeros(n_episodes)
        self.unneeded_robots_sum = np.zeros(n_episodes)

    def record(self, readings: Readings) -> np.ndarray:
        """Add one step; returns the (E, M) number of robots observing each target."""
        coverage = readings.target_seen  # (E, R, M)
        observers = coverage.sum(axis=1)
        self.waste_steps += (observers >= 2).any(axis=-1)
        self.targets_observed_sum += (observers >= 1).sum(axis=-1)
        self.free_robots_sum += free_robots(coverage)
        self.unneeded_robots_sum += self.n_robots - minimum_cover_size(coverage)
        self.steps += 1
        return observers

    @property
    def waste_time_s(self) -> np.ndarray:
        return self.waste_steps * self.control_dt

    @property
    def mean_targets_observed(self) -> np.ndarray:
        return self.targets_observed_sum / max(self.steps, 1)

    @property
    def targets_observed_fraction(self) -> np.ndarray:
        return self.mean_targets_observed / self.n_targets

    @property
    def mean_free_robots(self) -> np.ndarray:
        """(E,) time-mean number of robots with no target in range."""
        return self.free_robots_sum / max(self.steps, 1)

    @property
    def mean_unneeded_robots(self) -> np.ndarray:
        """(E,) time-mean number of robots outside a smallest set that observes every
        observed target."""
        return self.unneeded_robots_sum / max(self.steps, 1)
