"""A toy model of the learner in state (1, 1): draws and |difference| from separation hazards.

Two robots share one target (state (1, 1): one other robot sensed, one target sensed). Each
holds an action (a weight) chosen by the learner's rule (the (1, 1) values plus uniform noise
of half-width `exploration`, the highest wins) on entering (1, 1) and after every
`reselect_steps` steps in it, and earns the learner's per-step reward there. During a step the
pair separates with probability hazard[i, j] / 1000 (i, j: robot 0's and robot 1's weight
indices in `actions`). A separation is the robots losing each other: the stayer keeps the
target (-> (0, 1)), the leaver keeps it or also loses it (-> (0, 0)); or, with probability
`target_only`, the leaver losing only the target (-> (1, 0)) while the stayer stays. Each
action earns the learner's reward for its robot's change of state (`reward_terms`; defaults:
-0.005 a step together, +2.005 to the stayer, +1.5 to a leaver that lost the target, -0.51 to
one that lost only the target). The pair meets again after a gap (geometric, mean
`gap_steps`) and both reselect. What happens outside (1, 1) never changes its values.

The read-out is the learner's (`preferred_weights`): each robot's highest (1, 1) value,
undecided when (1, 1) was never visited or the highest value is shared. Values are kept as
counts of each reward and summed in one order, so equal histories give bit-equal values, as
the learner's step-by-step sums do. It runs event by event (a reselection block or a gap at
a time), vectorised over episodes, with one seeded generator.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from museum_mj.control.learner import learner_state, reward_terms
from museum_mj.lab.stats import Interval, wilson
from museum_mj.sim.params import LearningParams
from museum_mj.sim.sensing import Readings


@dataclass(frozen=True)
class ToyPrediction:
    """What the toy predicts for E episodes of T joint steps.

    Attributes:
        draw_rate: fraction of decided pairs whose two learned (1, 1) weights are equal, with
            its Wilson 95 % interval (n = decided pairs).
        difference_counts: decided pairs per |weight difference| (keys "0.0", "0.5", "1.0").
        undecided_fraction: fraction of pairs where at least one robot has no (1, 1) weight.
        separations_per_1000: separations per 1000 joint steps spent in (1, 1).
        together_fraction: fraction of all joint steps spent in (1, 1).
        inputs: the arguments that made it (hazard matrix per 1000 joint steps, episodes,
            steps, seed, gap_steps, leaver_loses_target, low_leaves, the learner's params).
    """

    draw_rate: Interval
    difference_counts: dict[str, int]
    undecided_fraction: float
    separations_per_1000: float
    together_fraction: float
    inputs: dict[str, Any]

    @property
    def difference_fractions(self) -> dict[str, float]:
        """The |difference| histogram as fractions of the decided pairs."""
        n = sum(self.difference_counts.values())
        return {k: (v / n if n else math.nan) for k, v in self.difference_counts.items()}

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (rates as fractions, the interval as estimate/low/high/n)."""
        return {
            "draw_rate": dataclasses.asdict(self.draw_rate),
            "difference_counts": dict(self.difference_counts),
            "difference_fractions": self.difference_fractions,
            "undecided_fraction": self.undecided_fraction,
            "separations_per_1000": self.separations_per_1000,
            "together_fraction": self.together_fraction,
            **self.inputs,
        }


def _readings(robot_seen: bool, target_seen: tuple[bool, bool]) -> Readings:
    """Readings of one episode, two robots, one target: the other robot at distance 0 when
    seen (so it is 'nearby' under any `nearby` radius), the target seen by each as given."""
    z = np.zeros
    seen = np.array([[[False, robot_seen], [robot_seen, False]]])
    targets = np.array(target_seen).reshape(1, 2, 1)
    return Readings(
        z((1, 2, 1, 2)), targets, z((1, 2, 2, 2)), seen, z((1, 2, 4, 2)), z((1, 2, 4), bool)
    )


def state_11_rewards(p: LearningParams) -> tuple[float, float, float, float]:
    """The learner's rewards to the action in force in (1, 1): (per step staying in (1, 1),
    separation keeping the target -> (0, 1), separation losing it too -> (0, 0), losing only
    the target -> (1, 0))."""
    if p.nearby is None:  # any sensed robot is nearby, as the scenario's default resolves it
        p = dataclasses.replace(p, nearby=math.inf)
    together = _readings(True, (True, True))
    before = learner_state(together, p.max_count)

    def total(readings: Readings) -> np.ndarray:
        terms = reward_terms(readings, learner_state(readings, p.max_count), before, p)
        return sum(terms.values())

    stay = total(together)[0, 0]
    apart = total(_readings(False, (True, False)))[0]  # robot 0 keeps the target, 1 loses it
    only = total(_readings(True, (True, False)))[0, 1]  # robot 1 loses it, still sees robot 0
    return float(stay), float(apart[0]), float(apart[1]), float(only)


def _geometric(rng: np.random.Generator, p: np.ndarray) -> np.ndarray:
    """Steps to the first success (1, 2, ...) at per-step probability p; inf where p = 0."""
    u = rng.random(p.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.ceil(np.log1p(-u) / np.log1p(-np.minimum(p, 1.0)))
    return np.where(p > 0, np.maximum(s, 1.0), np.inf)


def predict(
    hazard_per_1000: np.ndarray,
    episodes: int,
    steps: int,
    seed: int,
    params: LearningParams | None = None,
    gap_steps: float = 1000.0,
    leaver_loses_target: float = 0.5,
    low_leaves: float = 0.5,
    target_only: float = 0.0,
) -> ToyPrediction:
    """Simulate the toy model of state (1, 1) and read out the learner's final weights.

    Args:
        hazard_per_1000: (A, A) separations per 1000 joint steps in (1, 1), [i, j] for robot
            0 on weight actions[i] and robot 1 on actions[j]; finite, >= 0, <= 1000.
        episodes: number of independent pairs (E >= 1).
        steps: joint control steps per episode, (1, 1) and gaps together (the paper's 20000).
        seed: seed of the one generator (the same seed and E give the same prediction).
        params: the learner's parameters (default: the paper's, `LearningParams()`).
        gap_steps: mean joint steps apart between a separation and the next encounter, and
            before the first (geometric, >= 1).
        leaver_loses_target: probability in [0, 1] that the leaver also loses the target.
        low_leaves: probability in [0, 1] that in a pair of unequal weights the lower weight
            leaves (equal weights: either robot, at random).
        target_only: probability in [0, 1] that a separation is instead the leaver losing
            only the target (both still see each other): the leaver's action earns the
            (1, 1) -> (1, 0) reward, the stayer's an ordinary step; both then wait a gap and
            reselect (in the learner the stayer keeps its action: an approximation).
    Raises:
        ValueError: one line naming the bad argument.
    """
    p = params or LearningParams()
    actions = np.asarray(p.actions, dtype=float)
    n_a = len(actions)
    h = np.asarray(hazard_per_1000, dtype=float)
    if h.shape != (n_a, n_a):
        raise ValueError(f"hazard_per_1000: need shape ({n_a}, {n_a}), got {h.shape}")
    if not np.isfinite(h).all() or (h < 0).any() or (h > 1000).any():
        raise ValueError("hazard_per_1000: every entry must be finite and in [0, 1000]")
    for name, value in (("episodes", episodes), ("steps", steps)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{name}: need an integer >= 1, got {value!r}")
    if not math.isfinite(gap_steps) or gap_steps < 1:
        raise ValueError(f"gap_steps: need a finite number >= 1, got {gap_steps!r}")
    if p.credit != "previous":
        raise ValueError(f"params.credit: the toy models credit 'previous' only, got {p.credit!r}")
    probabilities = {"leaver_loses_target": leaver_loses_target, "low_leaves": low_leaves}
    for name, value in {**probabilities, "target_only": target_only}.items():
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"{name}: need a probability in [0, 1], got {value!r}")

    rewards = np.array(state_11_rewards(p))  # by kind: step, keep, lose, target only
    rng = np.random.default_rng(seed)
    counts = np.zeros((episodes, 2, n_a, 4), dtype=np.int64)  # rewards earned, by kind
    visited = np.zeros(episodes, dtype=bool)
    action = np.zeros((episodes, 2), dtype=np.int64)
    t = _geometric(rng, np.full(episodes, 1.0 / gap_steps))  # the first entry into (1, 1)
    together = np.zeros(episodes, dtype=bool)
    separations = together_steps = 0

    def select(mask: np.ndarray) -> None:
        values = p.initial_value + counts[mask] @ rewards  # (m, 2, A), one summing order
        noise = (2 * rng.random(values.shape) - 1) * p.exploration
        action[mask] = (values + noise).argmax(axis=-1)

    while (live := t < steps).any():
        enter = live & ~together  # the entry step: the state changes, both select
        visited |= enter
        select(enter)
        together |= enter
        idx = np.flatnonzero(live & together & ~enter)
        if idx.size == 0:
            continue
        a0, a1 = action[idx, 0], action[idx, 1]
        block = np.minimum(p.reselect_steps, steps - t[idx])
        split = _geometric(rng, h[a0, a1] / 1000.0)
        apart = split <= block
        n = np.where(apart, split - 1, block).astype(np.int64)  # steps earning r_step
        for r, a in ((0, a0), (1, a1)):
            counts[idx, r, a, 0] += n
        together_steps += int(np.where(apart, split, block).sum())
        sep = idx[apart]
        separations += sep.size
        s0, s1 = a0[apart], a1[apart]
        low_first = rng.random(sep.size) < low_leaves
        coin = rng.random(sep.size) < 0.5
        leaver = np.where(s0 == s1, coin, np.where(s0 < s1, ~low_first, low_first)).astype(int)
        lost = rng.random(sep.size) < leaver_loses_target
        only = rng.random(sep.size) < target_only
        for r, a in ((0, s0), (1, s1)):
            kind = np.where(only, np.where(leaver == r, 3, 0), np.where((leaver == r) & lost, 2, 1))
            counts[sep, r, a, kind] += 1
        t[idx] += np.where(apart, split, block)
        gaps = _geometric(rng, np.full(sep.size, 1.0 / gap_steps))
        t[sep] += gaps
        together[sep] = False
        stay = idx[~apart]
        select(stay[t[stay] < steps])  # reselect after a full block in (1, 1)

    values = p.initial_value + counts @ rewards  # (E, 2, A)
    best = values.max(axis=-1, keepdims=True)
    unique = (values == best).sum(axis=-1) == 1
    weight = np.where(unique & visited[:, None], actions[values.argmax(axis=-1)], np.nan)
    decided = ~np.isnan(weight).any(axis=-1)
    diff = np.abs(weight[decided, 0] - weight[decided, 1])
    keys = sorted({abs(float(x - y)) for x in actions for y in actions})
    hist = {str(k): int(np.isclose(diff, k).sum()) for k in keys}
    return ToyPrediction(
        draw_rate=wilson(hist[str(keys[0])], int(decided.sum())),
        difference_counts=hist,
        undecided_fraction=float(1 - decided.mean()),
        separations_per_1000=1000 * separations / together_steps if together_steps else 0.0,
        together_fraction=together_steps / (episodes * steps),
        inputs={
            "hazard_per_1000": h.tolist(),
            "episodes": episodes,
            "steps": steps,
            "seed": seed,
            "gap_steps": gap_steps,
            "leaver_loses_target": leaver_loses_target,
            "low_leaves": low_leaves,
            "target_only": target_only,
            "params": dataclasses.asdict(p),
        },
    )


def _hazard_arg(text: str) -> np.ndarray:
    """--hazard MIXED,EQUAL (off-diagonal, diagonal) or the nine entries row by row."""
    try:
        h = np.array([float(x) for x in text.split(",")])
    except ValueError:
        h = np.array([])
    if h.size == 2:
        return np.where(np.eye(3, dtype=bool), h[1], h[0])
    if h.size != 9:
        raise ValueError(f"--hazard {text!r}: need MIXED,EQUAL or 9 numbers, comma-separated")
    return h.reshape(3, 3)


_OPTIONS = (  # predict's arguments: name, type, default, help with the unit
    ("episodes", int, 4000, "pairs simulated"),
    ("steps", int, 20000, "joint control steps per episode"),
    ("seed", int, 0, "seed of the generator"),
    ("gap_steps", float, 1000.0, "mean joint steps apart before each encounter"),
    ("leaver_loses_target", float, 0.5, "probability the leaver also loses the target"),
    ("low_leaves", float, 0.5, "probability the lower of two unequal weights leaves"),
    ("target_only", float, 0.0, "probability a separation is the leaver losing only the target"),
)


def main(argv: list[str] | None = None) -> int:
    """`python -m museum_mj.lab.toy --hazard MIXED,EQUAL [...]`: the prediction in one line,
    or as JSON with --json; exit codes as `museum_mj.lab.cli` (2 for bad input)."""
    from museum_mj.lab.cli import EXIT_STATUS, Parser, UsageError, cli_main

    def body() -> int:
        p = Parser(prog="python -m museum_mj.lab.toy", epilog=EXIT_STATUS)
        p.add_argument(
            "--hazard",
            required=True,
            help="per 1000 joint steps: MIXED,EQUAL or the 9 entries of the matrix, row by row",
        )
        for name, kind, default, text in _OPTIONS:
            flag = "--" + name.replace("_", "-")
            p.add_argument(flag, type=kind, default=default, help=f"{text} (default {default})")
        p.add_argument("--json", action="store_true", help="print the prediction as JSON")
        a = p.parse_args(argv)
        try:
            r = predict(_hazard_arg(a.hazard), **{o[0]: getattr(a, o[0]) for o in _OPTIONS})
        except ValueError as err:
            raise UsageError(str(err)) from None
        shares = ", ".join(f"|d| {k}: {v:.1%}" for k, v in r.difference_fractions.items())
        print(
            json.dumps(r.to_json())
            if a.json
            else f"draws {r.draw_rate.text(3)} of {r.draw_rate.n} decided; {shares}; undecided "
            f"{r.undecided_fraction:.1%}; {r.separations_per_1000:.2f} separations per 1000 "
            "steps together"
        )
        return 0

    return cli_main("museum_mj.lab.toy", body)


if __name__ == "__main__":
    raise SystemExit(main())
