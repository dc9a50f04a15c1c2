"""The toy model of state (1, 1) against the full learner, on the learner's own exits.

    python experiments/toy_validation.py [--fade M] [--group G] [--episodes N] [--steps T]

Runs the concurrent learner on 1t2r (kinematic twin, `--fade` None for the default A-CMOMMT
attraction, or a fade start in m) and watches every control step of every episode:

- a pair is *together* when the robots sense each other and both sense the target;
- a step that starts together and ends apart is an *exit*, counted in the cell of the two
  weights in force during it, and classified: the robots lost each other (keeping the target
  both, one or none), or one robot lost only the target ("target only");
- for target-only exits of unequal weights, whether the lower weight left.

It then feeds the measured hazards per 1000 steps together, the mean gap between encounters,
the target-only share and the low-weight share to `museum_mj.lab.toy.predict` and prints
one JSON line: the learner's draw rate in (1, 1) and |difference| histogram beside the toy's,
and the difference learner minus toy with its 95 % interval (Newcombe).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from museum_mj.episode import StepView, run_episodes
from museum_mj.lab.stats import rate_difference, wilson
from museum_mj.lab.toy import predict
from museum_mj.sim.params import APFParams
from museum_mj.sim.scenario import Scenario

KINDS = ("mutual_both_keep", "mutual_one_loses", "mutual_both_lose", "target_only")


class ExitCounter:
    """`on_step` observer of a 1t2r batch: steps together and exits per weight cell."""

    def __init__(self, sc: Scenario, n_episodes: int):
        self.range = sc.sensing_range
        self.actions = np.asarray(sc.learning.actions)
        a = len(self.actions)
        self.at_risk = np.zeros((a, a))
        self.exits = np.zeros((a, a))
        self.kinds = dict.fromkeys(KINDS, 0)
        self.low_left, self.mixed_target_only = 0, 0
        self.apart_steps, self.entries = 0, 0
        self.together = np.zeros(n_episodes, bool)
        self.started = False

    def __call__(self, view: StepView) -> None:
        p, t = view.robot_poses[..., :2], view.target_positions[:, 0]
        robots = np.hypot(*(p[:, 0] - p[:, 1]).T)
        target = np.hypot(*(p - t[:, None]).transpose(2, 0, 1))  # (E, 2)
        together = (robots <= self.range) & (target <= self.range).all(axis=1)
        w = np.searchsorted(self.actions, view.weights)  # weight indices in force
        if self.started:
            at = np.flatnonzero(self.together)
            np.add.at(self.at_risk, (w[at, 0], w[at, 1]), 1)
            out = np.flatnonzero(self.together & ~together)
            np.add.at(self.exits, (w[out, 0], w[out, 1]), 1)
            self._classify(out, robots, target, w)
        self.apart_steps += int((~together).sum())
        self.entries += int((together & ~self.together).sum())
        self.together, self.started = together, True

    def _classify(self, out: np.ndarray, robots: np.ndarray, target: np.ndarray,
                  w: np.ndarray) -> None:  # fmt: skip
        keep = (target[out] <= self.range).sum(axis=1)
        mutual = robots[out] > self.range
        for kind, mask in zip(KINDS, (mutual & (keep == 2), mutual & (keep == 1),
                                      mutual & (keep == 0), ~mutual), strict=True):  # fmt: skip
            self.kinds[kind] += int(mask.sum())
        only = out[~mutual]
        lost = target[only] > self.range  # (k, 2)
        one = lost.sum(axis=1) == 1
        wk, lo = w[only][one], lost[one]
        mixed = wk[:, 0] != wk[:, 1]
        low_is = np.where(wk[:, 0] < wk[:, 1], lo[:, 0], lo[:, 1])
        self.low_left += int((low_is & mixed).sum())
        self.mixed_target_only += int(mixed.sum())

    def toy_inputs(self) -> dict[str, object]:
        off = ~np.eye(len(self.actions), dtype=bool)
        total = max(sum(self.kinds.values()), 1)
        return {
            "hazard_per_1000": 1000 * self.exits / np.maximum(self.at_risk, 1),
            "mixed": 1000 * self.exits[off].sum() / max(self.at_risk[off].sum(), 1),
            "equal": 1000 * np.trace(self.exits) / max(np.trace(self.at_risk), 1),
            "gap_steps": max(self.apart_steps / max(self.entries, 1), 1.0),
            "target_only": self.kinds["target_only"] / total,
            "low_leaves": self.low_left / max(self.mixed_target_only, 1),
        }


def histogram(differences: list[float]) -> dict[str, float]:
    n = max(len(differences), 1)
    return {k: round(sum(abs(d) == float(k) for d in differences) / n, 3)
            for k in ("0.0", "0.5", "1.0")}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fade", type=float, default=None, help="target fade start, m")
    parser.add_argument("--group", default="homogeneous", help="homogeneous or heterogeneous")
    parser.add_argument("--episodes", type=int, default=300, help="learning episodes")
    parser.add_argument("--steps", type=int, default=20000, help="control steps per episode")
    parser.add_argument("--first-seed", type=int, default=0, help="seed of the first episode")
    parser.add_argument("--toy-episodes", type=int, default=4000, help="episodes of the toy")
    args = parser.parse_args()
    sc = Scenario.preset("1t2r", group=args.group, apf=APFParams(target_fade=args.fade))
    counter = ExitCounter(sc, args.episodes)
    seeds = list(range(args.first_seed, args.first_seed + args.episodes))
    t0 = time.perf_counter()
    results = run_episodes(sc, "learning", "kinematic", seeds, args.steps, on_step=counter)
    wall = time.perf_counter() - t0
    draws = [r.policy_report["draw_11"] for r in results]
    decided = [d for d in draws if d is not None]
    inputs = counter.toy_inputs()
    toy = predict(inputs["hazard_per_1000"], args.toy_episodes, args.steps, 0,
                  params=sc.learning, gap_steps=inputs["gap_steps"],
                  target_only=inputs["target_only"], low_leaves=inputs["low_leaves"])  # fmt: skip
    full = wilson(sum(decided), len(decided))
    gap = rate_difference(sum(decided), len(decided), toy.difference_counts["0.0"],
                          toy.draw_rate.n)  # fmt: skip
    differences = [r.policy_report["weight_difference_11"] for r in results
                   if r.policy_report["weight_difference_11"] is not None]  # fmt: skip
    print(json.dumps({
        "fade": args.fade, "group": args.group, "episodes": args.episodes,
        "steps": args.steps, "wall_s": round(wall, 1),
        "hazard_per_1000": np.round(inputs["hazard_per_1000"], 2).tolist(),
        "mixed_per_1000": round(inputs["mixed"], 2), "equal_per_1000": round(inputs["equal"], 2),
        "exits": int(counter.exits.sum()), "exit_kinds": counter.kinds,
        "gap_steps": round(inputs["gap_steps"], 1),
        "target_only": round(inputs["target_only"], 3),
        "low_leaves": round(inputs["low_leaves"], 3),
        "learner_draws": full.text(3), "learner_undecided": 1 - len(decided) / args.episodes,
        "learner_histogram": histogram(differences),
        "toy_draws": toy.draw_rate.text(3), "toy_undecided": round(toy.undecided_fraction, 3),
        "toy_histogram": {k: round(v, 3) for k, v in toy.difference_fractions.items()},
        "learner_minus_toy": gap.text(3),
    }))  # fmt: skip


if __name__ == "__main__":
    main()
