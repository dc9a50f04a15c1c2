"""Hand-made test inputs: readings in the observing robot's frame for the controller tests,
and a spy policy module for the command-line tests."""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from museum_mj.sim.sensing import Readings


def hand_readings(
    n_robots: int = 2,
    n_targets: int = 1,
    n_episodes: int = 1,
    targets: dict | None = None,
    robots: dict | None = None,
    walls: dict | None = None,
) -> Readings:
    """Readings with only the listed objects seen.

    targets: {(e, r, m): (x, y)}, robots: {(e, i, j): (x, y)}, walls: {(e, r, k): (x, y)},
    all in the observing robot's frame. Everything else is unseen and zeroed.
    """
    E, R, M = n_episodes, n_robots, n_targets
    t_xy, t_seen = np.zeros((E, R, M, 2)), np.zeros((E, R, M), bool)
    r_xy, r_seen = np.zeros((E, R, R, 2)), np.zeros((E, R, R), bool)
    w_xy, w_seen = np.zeros((E, R, 4, 2)), np.zeros((E, R, 4), bool)
    for xy, seen, items in ((t_xy, t_seen, targets), (r_xy, r_seen, robots), (w_xy, w_seen, walls)):
        for key, value in (items or {}).items():
            xy[key] = value
            seen[key] = True
    return Readings(t_xy, t_seen, r_xy, r_seen, w_xy, w_seen)


def stack_episodes(*parts: Readings) -> Readings:
    """The readings of several batches as one batch, episodes in order."""
    return Readings(
        *(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(Readings))
    )


# A user policy module for command-line tests: weight 1.0 like apf, and it touches
# ./simulated at the first step of an episode, so a test can tell whether anything ran.
SPY = '''
from pathlib import Path

import numpy as np


class Spy:
    """Weight 1.0, like apf; touches ./simulated at the first step of an episode."""

    def __init__(self, scenario, n_episodes, rngs):
        self.weights = np.ones((n_episodes, scenario.n_robots))
        self.stepped = False

    def update(self, readings):
        if not self.stepped:
            Path("simulated").touch()
            self.stepped = True
        return self.weights
'''
