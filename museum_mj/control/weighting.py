"""Weight policies: the attraction weight each robot puts on the targets it senses.

A weight policy is a class built as `Policy(scenario, n_episodes, rngs)` (rngs: one
`numpy.random.Generator` per episode, for the policy's own randomness) with

- `weights`: the (E, R) attraction weights in force (dimensionless);
- `update(readings) -> (E, R)`: called once per control step before the controller acts,
  each robot deciding from its own readings only;
- optionally `report() -> list[dict]`: one dict per episode of what the policy wants in the
  episode's result (JSON values go into the row, numpy arrays into the run's .npz).

`POLICIES` maps the paper's modes to their classes: `apf` (`FixedWeight`, weight 1.0),
`all-adjust` (`museum_mj.control.all_adjust.AllAdjust`) and `learning`
(`museum_mj.control.learner.ConcurrentLearner`). `policy_class` also accepts
`package.module:ClassName`, so a researcher's own policy runs through `run`, `sweep` and
`report` without touching this package.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from museum_mj.control.all_adjust import AllAdjust
from museum_mj.control.learner import ConcurrentLearner
from museum_mj.control.policy_values import PolicyError
from museum_mj.sim.scenario import ConfigError, Scenario
from museum_mj.sim.sensing import Readings


class WeightPolicy(Protocol):
    weights: np.ndarray

    def __init__(
        self, scenario: Scenario, n_episodes: int, rngs: Sequence[np.random.Generator]
    ) -> None: ...

    def update(self, readings: Readings) -> np.ndarray: ...


class FixedWeight:
    """Pure APF: the attraction weight stays at 1.0."""

    weight = 1.0

    def __init__(
        self,
        scenario: Scenario,
        n_episodes: int,
        rngs: Sequence[np.random.Generator] = (),
    ):
        self.weights = np.full((n_episodes, scenario.n_robots), self.weight)

    def update(self, readings: Readings) -> np.ndarray:
        return self.weights


POLICIES: dict[str, type[Any]] = {
    "apf": FixedWeight,
    "all-adjust": AllAdjust,
    "learning": ConcurrentLearner,
}
MODES = tuple(POLICIES)  # the paper's three


def policy_class(mode: str) -> type[Any]:
    """The class of `mode`: a name in `POLICIES` or `package.module:ClassName`."""
    if mode in POLICIES:
        return POLICIES[mode]
    if ":" not in mode:
        raise ConfigError(
            f"mode: unknown mode {mode!r}; choose from {list(POLICIES)} or give "
            "package.module:ClassName"
        )
    module_name, _, class_name = mode.partition(":")
    try:
        module = importlib.import_module(module_name)
    except (Exception, SystemExit) as err:  # a failing (or exiting) import is a bad --mode
        reason = f"it called sys.exit({err.code!r})" if isinstance(err, SystemExit) else err
        raise ConfigError(f"mode: cannot import {module_name!r}: {reason}") from None
    cls = getattr(module, class_name, None)
    if not isinstance(cls, type):
        raise ConfigError(f"mode: {module_name!r} has no class {class_name!r}")
    if not callable(getattr(cls, "update", None)):
        raise ConfigError(f"mode: {mode} has no update(readings) method")
    return cls


def policy_memory(mode: str, scenario: Scenario, n_episodes: int) -> dict[str, int]:
    """The bytes a policy's own arrays take for a batch, by parameter (its optional
    `memory_bytes(scenario, n_episodes)`; {} if it declares none)."""
    declared = getattr(policy_class(mode), "memory_bytes", None)
    return {} if declared is None else dict(declared(scenario, n_episodes))


def make_policy(mode: str, scenario: Scenario, rngs: Sequence[np.random.Generator]) -> WeightPolicy:
    """The weight policy of `mode` for len(rngs) episodes of `scenario`."""
    policy = policy_class(mode)(scenario, len(rngs), list(rngs))
    shape = (len(rngs), scenario.n_robots)
    if np.shape(getattr(policy, "weights", None)) != shape:
        raise ConfigError(f"mode: {mode}.weights must be an array of shape {shape}")
    return policy


def policy_reports(policy: object, n_episodes: int, mode: str = "") -> list[dict[str, Any]]:
    """The policy's per-episode report, or empty dicts if it has no `report` method.

    Raises:
        PolicyError: report() raised or did not return one dict per episode.
    """
    report = getattr(policy, "report", None)
    if report is None:
        return [{} for _ in range(n_episodes)]
    try:
        reports = list(report())
    except (Exception, SystemExit) as err:
        raise PolicyError(f"mode {mode}: report() raised {type(err).__name__}: {err}") from None
    if len(reports) != n_episodes or not all(isinstance(r, dict) for r in reports):
        raise PolicyError(f"mode {mode}: report() must return one dict per episode ({n_episodes})")
    return reports
