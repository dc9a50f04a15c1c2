"""The compiled engine's weight policies (issue 14) against the NumPy reference.

The reference policy and the engine's are driven through the same randomised sequence of
readings (seen masks that persist and flip, positions that wander within and beyond the
crowding and nearby radii) for a few hundred steps on 1t2r and 3t3r, both groups; weights,
target weights, state-action values, visits, actions, states and reward terms are compared at
every step, the learning trace at every window. The learner's uniforms are drawn by a
`BlockNoise` on generators seeded like the reference's own, so the engine consumes the
reference's draws in its order. Each run also asserts that its edge cases happened: an
encounter starting and ending, a target lost and regained, the weight at `min_weight`, ties
in the learner's values, a state change on a reselection step, counts beyond `max_count`.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("warp", reason="warp-lang is not installed: the compiled engine needs it")

from museum_mj import Scenario  # noqa: E402
from museum_mj.control.all_adjust import AllAdjust, crowded_on_targets  # noqa: E402
from museum_mj.control.learner import ConcurrentLearner  # noqa: E402
from museum_mj.control.weighting import FixedWeight  # noqa: E402
from museum_mj.engine import policy_arrays as engine  # noqa: E402
from museum_mj.sim.params import AllAdjustParams, LearningParams  # noqa: E402
from museum_mj.sim.seeding import BlockNoise  # noqa: E402
from museum_mj.sim.sensing import Readings  # noqa: E402

TOL = 1e-12
STEPS = 300
EPISODES = 6
CASES = [(name, group) for name in ("1t2r", "3t3r") for group in ("homogeneous", "heterogeneous")]


def reading_sequence(sc: Scenario, steps: int, seed: int, flip: float = 0.12) -> list[Readings]:
    """`steps` readings of EPISODES episodes: each mask entry flips with probability `flip`
    per step, positions random-walk in the sensing disc's bounding box; unseen read zero."""
    rng = np.random.default_rng(seed)
    n_r, n_t = sc.n_robots, sc.n_targets
    reach = sc.sensing_range
    t_seen = rng.random((EPISODES, n_r, n_t)) < 0.5
    r_seen = rng.random((EPISODES, n_r, n_r)) < 0.5
    t_xy = rng.uniform(-reach, reach, (EPISODES, n_r, n_t, 2))
    r_xy = rng.uniform(-reach, reach, (EPISODES, n_r, n_r, 2))
    off_diagonal = ~np.eye(n_r, dtype=bool)
    out = []
    for _ in range(steps):
        t_seen = t_seen ^ (rng.random(t_seen.shape) < flip)
        r_seen = (r_seen ^ (rng.random(r_seen.shape) < flip)) & off_diagonal
        t_xy = np.clip(t_xy + rng.normal(0.0, 0.08, t_xy.shape), -reach, reach)
        r_xy = np.clip(r_xy + rng.normal(0.0, 0.08, r_xy.shape), -reach, reach)
        walls = np.zeros((EPISODES, n_r, 4, 2)), np.zeros((EPISODES, n_r, 4), dtype=bool)
        out.append(Readings(t_xy * t_seen[..., None], t_seen.copy(),
                            r_xy * r_seen[..., None], r_seen.copy(), *walls))  # fmt: skip
    return out


def test_apf_weights_are_one() -> None:
    sc = Scenario.preset("3t3r")
    ours = engine.FixedWeightArrays(sc, EPISODES)
    reference = FixedWeight(sc, EPISODES)
    for readings in reading_sequence(sc, 3, seed=1):
        np.testing.assert_array_equal(ours.update(readings), reference.update(readings))


ALL_ADJUST = list(itertools.product(("per-encounter", "per-step"), ("target", "robot"),
                                    ("on-loss", "per-step")))  # fmt: skip


@pytest.mark.parametrize("name,group", CASES)
@pytest.mark.parametrize("rule,scope,recovery", ALL_ADJUST)
def test_all_adjust_step_by_step(name: str, group: str, rule: str, scope: str,
                                 recovery: str) -> None:  # fmt: skip
    # per-encounter with per-step recovery is back at 1.0 after each encounter: only a floor
    # above the first decrease (0.95) is ever reached
    floor = 0.96 if (rule, recovery) == ("per-encounter", "per-step") else 0.93
    params = AllAdjustParams(rule=rule, scope=scope, recovery=recovery, robot_near_target=0.35,
                             min_weight=floor)  # fmt: skip
    sc = Scenario.preset(name, group, all_adjust=params)
    ours, reference = engine.AllAdjustArrays(sc, EPISODES), AllAdjust(sc, EPISODES)
    began = ended = regained = floored = False
    crowded = np.zeros((EPISODES, sc.n_robots, sc.n_targets), dtype=bool)
    seen = np.zeros_like(crowded)
    for readings in reading_sequence(sc, STEPS, seed=len(name) + 7 * ALL_ADJUST.index(
            (rule, scope, recovery))):  # fmt: skip
        want = reference.update(readings)
        np.testing.assert_allclose(ours.update(readings), want, rtol=0, atol=TOL)
        if scope == "target":
            np.testing.assert_allclose(ours.target_weights, reference.target_weights, rtol=0,
                                       atol=TOL)  # fmt: skip
        else:
            assert ours.target_weights is None
        now = crowded_on_targets(readings, params.robot_near_target)
        began |= (now & ~crowded).any()
        ended |= (crowded & ~now).any()
        regained |= (readings.target_seen & ~seen).any() and (seen & ~readings.target_seen).any()
        weights = reference.target_weights if scope == "target" else want
        floored |= (weights == params.min_weight).any()
        crowded, seen = now, readings.target_seen
    assert began and ended and regained and floored


def one_robot_readings(targets: list[tuple[float, float] | None],
                       other: tuple[float, float] | None) -> Readings:  # fmt: skip
    """Readings of EPISODES equal episodes of 3t3r's shape where robot 0 senses `targets`
    (None: out of range) and robot 1 at `other`; robots 1 and 2 sense nothing."""
    t_xy, t_seen = np.zeros((EPISODES, 3, 3, 2)), np.zeros((EPISODES, 3, 3), dtype=bool)
    r_xy, r_seen = np.zeros((EPISODES, 3, 3, 2)), np.zeros((EPISODES, 3, 3), dtype=bool)
    for m, xy in enumerate(targets):
        if xy is not None:
            t_xy[:, 0, m], t_seen[:, 0, m] = xy, True
    if other is not None:
        r_xy[:, 0, 1], r_seen[:, 0, 1] = other, True
    walls = np.zeros((EPISODES, 3, 4, 2)), np.zeros((EPISODES, 3, 4), dtype=bool)
    return Readings(t_xy, t_seen, r_xy, r_seen, *walls)


@pytest.mark.parametrize("rule,scope,recovery", ALL_ADJUST)
def test_all_adjust_hand_made_encounters(rule: str, scope: str, recovery: str) -> None:
    """Targets 0 and 1 equally far (0.3 m ahead and to the left): the nearest is the first;
    robot 1 comes next to target 1 for two encounters, leaves, target 1 is lost and
    regained, then both targets are lost."""
    params = AllAdjustParams(rule=rule, scope=scope, recovery=recovery, robot_near_target=0.1)
    sc = Scenario.preset("3t3r", all_adjust=params)
    ours, reference = engine.AllAdjustArrays(sc, EPISODES), AllAdjust(sc, EPISODES)
    both, near, far = [(0.3, 0.0), (0.0, 0.3), None], (0.05, 0.3), (-0.4, 0.0)
    script = [(both, None), (both, near), (both, near), (both, far), (both, near),
              (both, near), (both, None), ([(0.3, 0.0), None, None], near),
              (both, near), ([None, None, None], near), (both, None)]  # fmt: skip
    tie_decided = False
    for targets, other in script:
        readings = one_robot_readings(targets, other)
        got = ours.update(readings)
        np.testing.assert_array_equal(got, reference.update(readings))
        if scope == "target":
            w = ours.target_weights
            np.testing.assert_array_equal(w, reference.target_weights)
            if readings.target_seen[0, 0, :2].all() and w[0, 0, 1] < w[0, 0, 0]:
                np.testing.assert_array_equal(got[:, 0], w[:, 0, 0])  # the first of equals
                tie_decided = True
    assert tie_decided or scope == "robot"


def test_all_adjust_defaults_on_the_paper_scenarios() -> None:
    """The default rule, scope, recovery and radius (the sensing range) of 3t3r."""
    sc = Scenario.preset("3t3r")
    ours, reference = engine.AllAdjustArrays(sc, EPISODES), AllAdjust(sc, EPISODES)
    for readings in reading_sequence(sc, 100, seed=5):
        np.testing.assert_allclose(ours.update(readings), reference.update(readings), rtol=0,
                                   atol=TOL)  # fmt: skip
        np.testing.assert_allclose(ours.target_weights, reference.target_weights, rtol=0,
                                   atol=TOL)  # fmt: skip


def drive_learner(sc: Scenario, steps: int, seed: int, window: int,
                  uniforms: np.ndarray | None = None) -> dict[str, bool]:  # fmt: skip
    """Run the reference learner and the engine's side by side, comparing everything at every
    step; returns which edge cases the run went through."""
    p = sc.learning
    n_actions = len(p.actions)
    rngs = [np.random.default_rng([seed, e]) for e in range(EPISODES)]
    reference = ConcurrentLearner(sc, EPISODES, rngs)
    reference._trace.WINDOW = window
    own = uniforms is None
    if own:  # the reference's own draws, from generators seeded like its own
        noise = BlockNoise([np.random.default_rng([seed, e]) for e in range(EPISODES)],
                           (sc.n_robots, n_actions))  # fmt: skip
        uniforms = np.stack([noise.next().copy() for _ in range(steps)])
    ours = engine.LearnerArrays(sc, EPISODES, uniforms.transpose(1, 0, 2, 3), window=window)
    seen: dict[str, bool] = dict.fromkeys(("tie", "changed_on_reselect", "clipped"), False)
    for t, readings in enumerate(reading_sequence(sc, steps, seed=seed, flip=0.06)):
        before = reference.state.copy(), reference.unchanged.copy()
        s = reference.observe(readings)
        values = reference.state_action_value[reference._e, reference._r, s[..., 0], s[..., 1]]
        explored = values + (2 * uniforms[t] - 1) * p.exploration
        seen["tie"] |= ((explored == explored.max(-1, keepdims=True)).sum(-1) > 1).any()
        weights = reference.update(readings, noise=None if own else uniforms[t])
        np.testing.assert_array_equal(ours.update(readings), weights)
        np.testing.assert_array_equal(ours.action, reference.action)
        np.testing.assert_array_equal(ours.state, reference.state)
        np.testing.assert_array_equal(ours.unchanged, reference.unchanged)
        np.testing.assert_array_equal(ours.visits, reference.visits)
        np.testing.assert_allclose(ours.state_action_value, reference.state_action_value,
                                   rtol=0, atol=TOL)  # fmt: skip
        assert ours.last_reward.keys() == reference.last_reward.keys()
        for term, want in reference.last_reward.items():
            np.testing.assert_allclose(ours.last_reward[term], want, rtol=0, atol=TOL)
        changed = (reference.state != before[0]).any(-1)
        seen["changed_on_reselect"] |= t > 0 and (changed & (before[1] + 1 >= p.reselect_steps)
                                                  ).any()  # fmt: skip
        counts = np.stack([readings.n_robots_seen, readings.n_targets_seen], -1)
        seen["clipped"] |= (counts > p.max_count).any()
    assert len(ours.counts) == len(reference._trace.counts) == steps // window
    for got, want in zip(ours.counts, reference._trace.counts, strict=True):
        np.testing.assert_array_equal(got, want)
    for got, want in zip(ours.values, reference._trace.values, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
    return seen


@pytest.mark.parametrize("name,group", CASES)
@pytest.mark.parametrize("credit", ["previous", "current"])
def test_learner_step_by_step(name: str, group: str, credit: str) -> None:
    """Reselection every 4 steps, counts clipped at 2 (3t3r senses up to 3 targets), a
    `nearby` radius inside the sensing range, and the trace in windows of 50 steps."""
    params = LearningParams(credit=credit, reselect_steps=4, max_count=2, nearby=0.3)
    sc = Scenario.preset(name, group, learning=params)
    seen = drive_learner(sc, STEPS, seed=11 + len(credit), window=50)
    assert seen["changed_on_reselect"]
    assert seen["clipped"] == (name == "3t3r")


def test_learner_paper_parameters() -> None:
    sc = Scenario.preset("3t3r")
    drive_learner(sc, 150, seed=3, window=40)


@pytest.mark.parametrize("credit", ["previous", "current"])
def test_learner_ties_go_to_the_first_action(credit: str) -> None:
    """Uniforms of two values only, so equal values meet equal noise: the first of the tied
    actions wins, as `argmax` decides; and with no exploration at all."""
    sc = Scenario.preset("3t3r", learning=LearningParams(credit=credit, reselect_steps=3))
    rng = np.random.default_rng(2)
    uniforms = rng.choice([0.25, 0.75], (120, EPISODES, sc.n_robots, 3))
    assert drive_learner(sc, 120, seed=4, window=30, uniforms=uniforms)["tie"]
    calm = Scenario.preset("1t2r", learning=LearningParams(credit=credit, exploration=0.0))
    assert drive_learner(calm, 120, seed=6, window=30)["tie"]


def test_learner_refuses_more_steps_than_its_draws() -> None:
    sc = Scenario.preset("1t2r")
    ours = engine.LearnerArrays(sc, EPISODES, np.zeros((EPISODES, 1, sc.n_robots, 3)))
    readings = reading_sequence(sc, 2, seed=0)
    ours.update(readings[0])
    with pytest.raises(ValueError, match="uniforms"):
        ours.update(readings[1])
