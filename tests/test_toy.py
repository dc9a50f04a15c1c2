"""museum_mj.lab.toy: the toy model of state (1, 1) on hazard matrices with known answers,
and against the real `ConcurrentLearner` driven step by step through the same story."""

from __future__ import annotations

import json

import numpy as np
import pytest

from museum_mj.control.learner import ConcurrentLearner
from museum_mj.lab.stats import rate_difference, wilson
from museum_mj.lab.toy import main, predict, state_11_rewards
from museum_mj.sim.params import LearningParams
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.sensing import Readings


def hazard(mixed: float, equal: float) -> np.ndarray:
    h = np.full((3, 3), float(mixed))
    np.fill_diagonal(h, equal)
    return h


def test_rewards_are_the_learners():
    assert state_11_rewards(LearningParams()) == pytest.approx((-0.005, 2.005, 1.5, -0.51))
    p = LearningParams(reward_state_change_robots=3.0, reward_near_robot=-0.02)
    assert state_11_rewards(p) == pytest.approx((-0.015, 3.005, 2.5, -0.52))


def test_no_separation_gives_two_independent_picks():
    r = predict(hazard(0, 0), episodes=3000, steps=20000, seed=1)
    assert r.draw_rate.low <= 1 / 3 <= r.draw_rate.high
    fractions = r.difference_fractions
    for key, chance in (("0.0", 1 / 3), ("0.5", 4 / 9), ("1.0", 2 / 9)):
        ci = wilson(r.difference_counts[key], r.draw_rate.n)
        assert ci.low <= chance <= ci.high, (key, fractions)
    assert r.separations_per_1000 == 0.0


def test_only_mixed_pairs_separating_leaves_almost_no_draws():
    r = predict(hazard(3, 0), episodes=2000, steps=20000, seed=2)
    assert r.draw_rate.n > 1900
    assert r.draw_rate.high < 0.05
    # both mixed kinds, |difference| 0.5 and 1.0, stay: two pairs of weights differ by 0.5
    # and one by 1.0
    assert r.difference_fractions["0.5"] > r.difference_fractions["1.0"] > 0.2


def test_exits_losing_only_the_target_reward_no_mixed_pair():
    """The leaver of a (1, 1) -> (1, 0) exit earns -0.51 and the stayer nothing: the mixed
    pairs' faster exits no longer make roles."""
    mutual = predict(hazard(3, 0), 1000, 20000, seed=2).draw_rate
    only = predict(hazard(3, 0), 1000, 20000, seed=2, target_only=1.0).draw_rate
    assert mutual.high < 0.05 and only.low > 0.25, (mutual.text(3), only.text(3))


def test_raising_the_mixed_to_equal_ratio_lowers_draws():
    rates = [predict(hazard(5 * k, 5), 2000, 20000, seed=3).draw_rate for k in (1, 2, 4)]
    assert rates[0].low <= 1 / 3 <= rates[0].high  # equal hazards: no role to learn
    for a, b in zip(rates, rates[1:], strict=False):
        assert b.high < a.low, [x.text(3) for x in rates]


def test_seeds():
    h = hazard(1.55, 1.14)
    a, b = predict(h, 300, 5000, seed=7), predict(h, 300, 5000, seed=7)
    assert a.to_json() == b.to_json()
    c = predict(h, 300, 5000, seed=8)
    assert c.to_json() != a.to_json()
    json.dumps(a.to_json())  # JSON-ready


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"hazard_per_1000": np.zeros((2, 3))}, "hazard_per_1000: need shape"),
        ({"hazard_per_1000": hazard(-1, 0)}, "hazard_per_1000: every entry"),
        ({"hazard_per_1000": hazard(np.nan, 0)}, "hazard_per_1000: every entry"),
        ({"episodes": 0}, "episodes"),
        ({"steps": 2.5}, "steps"),
        ({"gap_steps": 0.5}, "gap_steps"),
        ({"low_leaves": 1.5}, "low_leaves"),
        ({"target_only": -0.1}, "target_only"),
        ({"params": LearningParams(credit="current")}, "params.credit"),
    ],
)
def test_bad_input(kwargs, match):
    args = {"hazard_per_1000": hazard(1, 1), "episodes": 10, "steps": 100, "seed": 0}
    with pytest.raises(ValueError, match=match):
        predict(**{**args, **kwargs})


def test_command_line(capsys):
    assert main(["--hazard", "3,0", "--episodes", "200", "--steps", "5000", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["hazard_per_1000"] == hazard(3, 0).tolist() and out["draw_rate"]["n"] > 150
    assert main(["--hazard", ",".join("012345678"), "--episodes", "20", "--steps", "300"]) == 0
    assert capsys.readouterr().out.startswith("draws ")
    for bad in (["--hazard", "3"], ["--hazard", "3,x"], ["--hazard", "3,0", "--low-leaves", "2"]):
        assert main(bad) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "museum_mj.lab.toy: error:" in err, err


def _readings(together: np.ndarray, has_target: np.ndarray) -> Readings:
    """(E,) pair together, (E, 2) each robot's target in range: readings of 2 robots, 1
    target, the other robot at distance 0 when seen."""
    e = len(together)
    seen = np.zeros((e, 2, 2), dtype=bool)
    seen[:, 0, 1] = seen[:, 1, 0] = together
    return Readings(
        target_xy=np.zeros((e, 2, 1, 2)),
        target_seen=has_target[..., None].copy(),
        robot_xy=np.zeros((e, 2, 2, 2)),
        robot_seen=seen,
        wall_xy=np.zeros((e, 2, 4, 2)),
        wall_seen=np.zeros((e, 2, 4), dtype=bool),
    )


def learner_story(h: np.ndarray, episodes: int, steps: int, gap: float, seed: int):
    """The toy's story told step by step to the real learner (leaver at random, losing the
    target half the time): draws and decided pairs in state (1, 1)."""
    sc = Scenario()
    rng = np.random.default_rng(seed)
    learner = ConcurrentLearner(
        sc, episodes, [np.random.default_rng([seed, e]) for e in range(episodes)]
    )
    together = np.zeros(episodes, dtype=bool)
    has_target = np.ones((episodes, 2), dtype=bool)
    action = learner.update(_readings(together, has_target))
    index = {w: i for i, w in enumerate(sc.learning.actions)}
    idx = np.vectorize(index.get)
    for _ in range(steps):
        a = idx(action)
        split = together & (rng.random(episodes) < h[a[:, 0], a[:, 1]] / 1000)
        meet = ~together & (rng.random(episodes) < 1 / gap)
        leaver = rng.integers(0, 2, episodes)
        lost = split & (rng.random(episodes) < 0.5)
        has_target[lost, leaver[lost]] = False
        has_target[meet] = True
        together = (together & ~split) | meet
        action = learner.update(_readings(together, has_target))
    rows = learner.report()
    draws = [r["draw_11"] for r in rows if r["draw_11"] is not None]
    return sum(draws), len(draws)


@pytest.mark.parametrize(("mixed", "equal"), [(0.0, 0.0), (5.0, 0.0), (10.0, 5.0)])
def test_the_toy_tells_the_learners_story(mixed, equal):
    """The real learner, fed step by step the readings of the toy's story, learns the draw
    rate the toy predicts (their difference's Newcombe interval holds 0) and leaves as many
    pairs undecided (ties and pairs that never met)."""
    h = hazard(mixed, equal)
    draws, decided = learner_story(h, episodes=300, steps=3000, gap=100.0, seed=4)
    toy = predict(h, episodes=4000, steps=3000, seed=5, gap_steps=100.0)
    diff = rate_difference(draws, decided, toy.difference_counts["0.0"], toy.draw_rate.n)
    assert diff.low <= 0 <= diff.high, (draws, decided, toy.draw_rate.text(3))
    undecided = 1 - decided / 300
    assert abs(undecided - toy.undecided_fraction) < 0.08, (undecided, toy.undecided_fraction)
