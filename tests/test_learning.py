"""The concurrent learner driven through scripted readings and scripted exploration noise.

Selection: value + (2u - 1) * exploration (exploration 1.0), highest wins. With every value
equal, noise that puts u = 0.99 on one action and 0 on the others (10 + 0.98 against
10 - 1) picks that action. Rewards (LearningParams defaults): TT +0.005 with a target in range,
NR -0.01 with another robot "nearby", by default within the 0.5 m sensing range (i.e. any
sensed robot; the old reading, `nearby=0.40`, is passed explicitly where a test is about it),
SC = (m - a)*0.5 - (n - b)*2.0 on a state change, added to the value of (previous state,
action in force during the step just taken).
"""

from __future__ import annotations

import numpy as np
import pytest
from handmade import hand_readings, stack_episodes

from museum_mj import Scenario
from museum_mj.control.learner import ConcurrentLearner
from museum_mj.sim.scenario import ConfigError, LearningParams

ACTIONS = (0.5, 1.0, 1.5)


def pick(action: int, n_episodes: int = 1, n_robots: int = 2) -> np.ndarray:
    """Noise (E, R, A) that selects `action` when the values are within ~1.9 of each other."""
    u = np.zeros((n_episodes, n_robots, len(ACTIONS)))
    u[..., action] = 0.99
    return u


def learner(n_episodes: int = 1, n_robots: int = 2, **overrides) -> ConcurrentLearner:
    p = LearningParams(**overrides)
    gens = [np.random.default_rng(100 + e) for e in range(n_episodes)]
    return ConcurrentLearner(Scenario.custom(n_robots, 1, learning=p), n_episodes, gens)


NOTHING = hand_readings()
# robot 0 sees the target 0.3 m ahead and robot 1 0.3 m to its left: state (1, 1), nearby
BOTH_NEAR = hand_readings(targets={(0, 0, 0): (0.3, 0.0)}, robots={(0, 0, 1): (0.0, 0.3)})
# the same, but robot 1 0.45 m away: sensed (<= 0.5), nearby by default, not within 0.40
BOTH_FAR = hand_readings(targets={(0, 0, 0): (0.3, 0.0)}, robots={(0, 0, 1): (0.0, 0.45)})
TARGET_ONLY = hand_readings(targets={(0, 0, 0): (0.3, 0.0)})  # state (0, 1)


def test_defaults_are_the_papers():
    p = LearningParams()
    assert p.actions == ACTIONS
    assert (p.initial_value, p.reward_track_target, p.reward_near_robot) == (10.0, 0.005, -0.01)
    assert (p.reward_state_change_targets, p.reward_state_change_robots) == (0.5, 2.0)
    assert (p.reselect_steps, p.exploration, p.credit) == (100, 1.0, "previous")
    # 'nearby' is not the paper's number: None, i.e. the sensing range, resolved by Scenario
    assert p.nearby is None
    sc = Scenario.preset("1t2r")
    assert sc.learning.nearby == sc.sensing_range == 0.5


def test_initial_values_and_first_update_only_selects():
    lrn = learner()
    assert lrn.state_action_value.shape == (1, 2, 9, 9, 3)
    np.testing.assert_array_equal(lrn.state_action_value, 10.0)
    w = lrn.update(BOTH_NEAR, noise=pick(2))
    np.testing.assert_array_equal(lrn.state_action_value, 10.0)  # no value changed
    np.testing.assert_array_equal(lrn.action, [[2, 2]])
    np.testing.assert_array_equal(w, [[1.5, 1.5]])
    np.testing.assert_array_equal(lrn.state[0, 0], [1, 1])  # (robots, targets)
    np.testing.assert_array_equal(lrn.state[0, 1], [0, 0])  # robot 1 sees nothing
    assert lrn.last_reward == {}


def test_noise_maps_to_plus_minus_exploration():
    lrn = learner(exploration=0.5)
    lrn.update(NOTHING, noise=pick(1))
    # pick(2) is u = (0, 0, 0.99): offsets (2u - 1)*0.5 = (-0.5, -0.5, +0.49).
    # Values (10.4, 10, 10) -> (9.9, 9.5, 10.49): action 2 wins.
    lrn.state_action_value[0, :, 0, 0, 0] = 10.4
    lrn.unchanged[:] = 99  # the next unchanged step is the 100th: it reselects
    lrn.update(NOTHING, noise=pick(2))
    np.testing.assert_array_equal(lrn.action, [[2, 2]])
    # Values (11, 10, 10) -> (10.5, 9.5, 10.49): action 0 wins (with exploration 1.0 it
    # would lose: 11 - 1 = 10 < 10 + 0.98).
    lrn.state_action_value[0, :, 0, 0, 0] = 11.0
    lrn.unchanged[:] = 99
    lrn.update(NOTHING, noise=pick(2))
    np.testing.assert_array_equal(lrn.action, [[0, 0]])


def test_track_target_reward():
    lrn = learner()
    lrn.update(TARGET_ONLY, noise=pick(1))  # robot 0 in (0, 1), action 1
    lrn.update(TARGET_ONLY, noise=pick(1))  # unchanged state: TT only
    np.testing.assert_allclose(lrn.last_reward["track_target"], [[0.005, 0.0]])
    np.testing.assert_array_equal(lrn.last_reward["near_robot"], [[0.0, 0.0]])
    np.testing.assert_array_equal(lrn.last_reward["state_change"], [[0.0, 0.0]])
    assert lrn.state_action_value[0, 0, 0, 1, 1] == 10.0 + 0.005
    # everything else untouched, robot 1's (0, 0) entries included (reward 0 there)
    v = lrn.state_action_value.copy()
    v[0, 0, 0, 1, 1] = 10.0
    np.testing.assert_array_equal(v, 10.0)


def test_near_robot_reward_only_within_nearby():
    lrn = learner(nearby=0.40)
    lrn.update(BOTH_NEAR, noise=pick(0))
    lrn.update(BOTH_NEAR, noise=pick(0))
    # unchanged (1, 1): TT + NR = 0.005 - 0.01 = -0.005
    np.testing.assert_allclose(lrn.last_reward["near_robot"], [[-0.01, 0.0]])
    assert lrn.state_action_value[0, 0, 1, 1, 0] == pytest.approx(10.0 - 0.005, abs=1e-15)

    lrn = learner(nearby=0.40)
    lrn.update(BOTH_FAR, noise=pick(0))
    lrn.update(BOTH_FAR, noise=pick(0))
    # sensed at 0.45 m but not within 0.40 m: TT only
    np.testing.assert_array_equal(lrn.last_reward["near_robot"], [[0.0, 0.0]])
    assert lrn.state_action_value[0, 0, 1, 1, 0] == pytest.approx(10.0 + 0.005, abs=1e-15)


def test_default_nearby_is_the_sensing_range():
    # robot 1 at 0.45 m: detected, so nearby: TT + NR = -0.005 (0.40 would not penalise it)
    lrn = learner()
    assert lrn.p.nearby == 0.5
    lrn.update(BOTH_FAR, noise=pick(0))
    lrn.update(BOTH_FAR, noise=pick(0))
    np.testing.assert_allclose(lrn.last_reward["near_robot"], [[-0.01, 0.0]])
    assert lrn.state_action_value[0, 0, 1, 1, 0] == pytest.approx(10.0 - 0.005, abs=1e-15)
    # at exactly the range (sensed, boundary included) it is nearby too; beyond, unsensed
    edge = hand_readings(targets={(0, 0, 0): (0.3, 0.0)}, robots={(0, 0, 1): (0.5, 0.0)})
    lrn.update(edge, noise=pick(0))
    assert lrn.last_reward["near_robot"][0, 0] == -0.01
    # a wider sensing range widens nearby with it
    wide = ConcurrentLearner(
        Scenario.preset("1t2r", sensing_range=0.7), 1, [np.random.default_rng()]
    )
    assert wide.p.nearby == 0.7


@pytest.mark.parametrize(("after", "nr"), [(BOTH_NEAR, -0.01), (BOTH_FAR, 0.0)])
def test_state_change_reward_arithmetic(after, nr):
    lrn = learner(nearby=0.40)
    lrn.update(NOTHING, noise=pick(2))  # state (0, 0), action 2 (weight 1.5)
    lrn.update(after, noise=pick(0))  # robot 0 -> (1, 1)
    # SC = (m - a)*0.5 - (n - b)*2.0 = (1 - 0)*0.5 - (1 - 0)*2.0 = -1.5; TT = +0.005
    expected = -1.5 + 0.005 + nr  # -1.505 (nearby) or -1.495
    terms = lrn.last_reward
    assert terms["state_change"][0, 0] == pytest.approx(-1.5, abs=1e-15)
    assert terms["track_target"][0, 0] == 0.005
    assert terms["near_robot"][0, 0] == nr
    total = terms["track_target"] + terms["near_robot"] + terms["state_change"]
    assert total[0, 0] == pytest.approx(expected, abs=1e-15)
    # applied to (previous state (0, 0), action in force 2), nowhere else
    assert lrn.state_action_value[0, 0, 0, 0, 2] == pytest.approx(10.0 + expected, abs=1e-12)
    assert lrn.state_action_value[0, 0, 0, 0, 2] - 10.0 == pytest.approx(total[0, 0], abs=1e-12)
    v = lrn.state_action_value.copy()
    v[0, 0, 0, 0, 2] = 10.0
    np.testing.assert_array_equal(v, 10.0)
    # the change reselected with the new noise
    np.testing.assert_array_equal(lrn.action[0], [0, 2])  # robot 1 unchanged: no reselection


def test_state_change_reward_losing_a_robot_and_gaining_targets():
    # 3 targets: from (robots 1, targets 0) to (robots 0, targets 2):
    # SC = (2 - 0)*0.5 - (0 - 1)*2.0 = 1.0 + 2.0 = 3.0; TT 0.005; no robot near
    before = hand_readings(n_targets=3, robots={(0, 0, 1): (0.3, 0.0)})
    after = hand_readings(n_targets=3, targets={(0, 0, 0): (0.3, 0.0), (0, 0, 2): (0.0, 0.2)})
    lrn = learner()
    lrn.update(before, noise=pick(1))
    lrn.update(after, noise=pick(1))
    assert lrn.last_reward["state_change"][0, 0] == pytest.approx(3.0, abs=1e-15)
    assert lrn.state_action_value[0, 0, 1, 0, 1] == pytest.approx(10.0 + 3.005, abs=1e-12)


def test_reward_terms_sum_to_the_applied_reward_over_a_script():
    script = [
        NOTHING,
        TARGET_ONLY,
        TARGET_ONLY,
        BOTH_NEAR,
        BOTH_FAR,
        BOTH_FAR,
        NOTHING,
        BOTH_NEAR,
        TARGET_ONLY,
    ]
    lrn = learner()
    rng = np.random.default_rng(5)
    lrn.update(script[0], noise=rng.random((1, 2, 3)))
    for readings in script[1:]:
        before = lrn.state_action_value.copy()
        s, a = lrn.state.copy(), lrn.action.copy()
        lrn.update(readings, noise=rng.random((1, 2, 3)))
        total = sum(lrn.last_reward.values())
        for r in range(2):
            idx = (0, r, s[0, r, 0], s[0, r, 1], a[0, r])
            assert lrn.state_action_value[idx] - before[idx] == pytest.approx(
                total[0, r], abs=1e-12
            )
            before[idx] = lrn.state_action_value[idx]
        np.testing.assert_array_equal(lrn.state_action_value, before)  # only that entry


def test_reselection_after_exactly_100_unchanged_steps():
    lrn = learner()
    lrn.update(NOTHING, noise=pick(0))  # call 0: selects action 0
    history = [lrn.action[0, 0]]
    for k in range(1, 260):
        # every later call offers a different winner: 2 until call 150, then 1
        lrn.update(NOTHING, noise=pick(2 if k <= 150 else 1))
        history.append(lrn.action[0, 0])
    history = np.array(history)
    # the values never change in (0, 0) (all rewards 0), so only reselection moves the action:
    # calls 1..99 keep 0; call 100 (the 100th unchanged step) reselects 2; call 200 reselects 1
    assert (history[:100] == 0).all()
    assert history[100] == 2
    assert (history[100:200] == 2).all()
    assert (history[200:] == 1).all()
    np.testing.assert_array_equal(lrn.state_action_value, 10.0)


def test_reselection_on_every_state_change_restarts_the_count():
    lrn = learner()
    lrn.update(NOTHING, noise=pick(0))  # call 0, action 0
    actions = [int(lrn.action[0, 0])]
    for k in range(1, 200):
        readings = TARGET_ONLY if k >= 50 else NOTHING  # the state changes at call 50 only
        if k == 50:
            noise = pick(1)
        elif k == 150:
            noise = pick(2)
        else:
            noise = pick(0 if k < 50 else 2)
        # (0, 1) gains +0.005 per step on the action in force; noise still dominates (< 1.98)
        lrn.update(readings, noise=noise)
        actions.append(int(lrn.action[0, 0]))
    actions = np.array(actions)
    assert (actions[:50] == 0).all()
    assert actions[50] == 1  # reselected at the change
    assert (actions[50:150] == 1).all()  # no reselection at call 100: count restarted at 50
    assert (actions[150:] == 2).all()  # 100 unchanged steps after the change


def test_each_change_reselects():
    # robot 0's state changes at every call: (0,0) (0,1) (1,1) (0,0) (0,1)
    script = [NOTHING, TARGET_ONLY, BOTH_FAR, NOTHING, TARGET_ONLY]
    # Each pick names an action still near 10 in the new state, so the noise decides:
    # call 3, state (0,0): values (10.505, 10, 10) [call 1: SC +0.5, TT +0.005 on action 0]
    #   + pick(1) offsets (-1, +0.98, -1) -> (9.505, 10.98, 9): action 1;
    # call 4, state (0,1): values (10, 7.995, 10) [call 2, (0,1) -> (1,1):
    #   SC (1-1)*0.5 - (1-0)*2.0 = -2.0, TT +0.005, NR -0.01 on action 1] + pick(2) ->
    #   (9, 6.995, 10.98): action 2.
    picks = [0, 1, 2, 1, 2]
    lrn = learner()
    for readings, a in zip(script, picks, strict=True):
        lrn.update(readings, noise=pick(a))
        assert lrn.action[0, 0] == a
        assert lrn.action[0, 1] == 0  # robot 1 never changes state: first pick only
    assert lrn.state_action_value[0, 0, 0, 0, 0] == pytest.approx(10.505, abs=1e-12)
    # (0,1) -> (1,1): SC = (1-1)*0.5 - (1-0)*2.0 = -2.0; TT 0.005; robot at 0.45 m is
    # nearby (within the 0.5 m sensing range): NR -0.01
    assert lrn.state_action_value[0, 0, 0, 1, 1] == pytest.approx(7.995, abs=1e-12)


def test_robots_are_independent():
    def run(robot1_script):
        lrn = learner()
        rng = np.random.default_rng(11)
        for r0, r1 in zip(robot0_script, robot1_script, strict=True):
            readings = hand_readings(targets={**r0, **r1})
            lrn.update(readings, noise=rng.random((1, 2, 3)))
        return lrn

    robot0_script = [{}, {(0, 0, 0): (0.3, 0.0)}, {(0, 0, 0): (0.3, 0.0)}, {}, {}] * 30
    quiet = [{}] * len(robot0_script)
    busy = [
        {(0, 1, 0): (0.1 * (k % 4) + 0.1, 0.0)} if k % 3 else {} for k in range(len(robot0_script))
    ]
    a, b = run(quiet), run(busy)
    np.testing.assert_array_equal(a.state_action_value[0, 0], b.state_action_value[0, 0])
    np.testing.assert_array_equal(a.visits[0, 0], b.visits[0, 0])
    assert a.action[0, 0] == b.action[0, 0]
    assert not np.array_equal(a.state_action_value[0, 1], b.state_action_value[0, 1])


def test_episodes_in_a_batch_are_independent():
    script = [NOTHING, TARGET_ONLY, BOTH_NEAR, BOTH_FAR, NOTHING] * 50
    other = [BOTH_NEAR, NOTHING, NOTHING, TARGET_ONLY] * 63

    rng = np.random.default_rng(2)
    noise = rng.random((len(script), 2, 2, 3))
    alone = learner(1)
    batch = learner(2)
    for k, readings in enumerate(script):
        alone.update(readings, noise=noise[k, :1])
        batch.update(stack_episodes(readings, other[k]), noise=noise[k])
    np.testing.assert_array_equal(batch.state_action_value[0], alone.state_action_value[0])
    np.testing.assert_array_equal(batch.action[0], alone.action[0])
    assert not np.array_equal(batch.state_action_value[1], batch.state_action_value[0])


def test_own_noise_streams_batch_equals_alone():
    # Without scripted noise, each episode draws from its own generator (BlockNoise).
    script = [NOTHING, TARGET_ONLY, BOTH_NEAR, BOTH_FAR] * 300  # > one 512-step block
    gens = [np.random.default_rng(s) for s in (1, 2, 3)]
    sc = Scenario.preset("1t2r")
    batch = ConcurrentLearner(sc, 3, gens)
    alone = ConcurrentLearner(sc, 1, [np.random.default_rng(2)])
    for readings in script:
        three = stack_episodes(readings, readings, readings)
        batch.update(three)
        alone.update(readings)
    np.testing.assert_array_equal(batch.state_action_value[1], alone.state_action_value[0])


def test_preferred_weights_nan_for_unvisited_and_ties():
    lrn = learner()
    lrn.update(NOTHING, noise=pick(0))  # (0, 0), action 0
    pref = lrn.preferred_weights()
    assert pref.shape == (1, 2, 9, 9)
    assert np.isnan(pref).all()  # (0, 0) visited but a 3-way tie at 10
    lrn.update(TARGET_ONLY, noise=pick(2))  # robot 0 -> (0, 1), action 2
    # (0, 0) action 0 got SC = (1-0)*0.5 + TT 0.005 = +0.505 -> unique best: weight 0.5
    lrn.update(TARGET_ONLY, noise=pick(0))  # unchanged: (0, 1) action 2 += 0.005
    pref = lrn.preferred_weights()
    assert pref[0, 0, 0, 0] == 0.5
    assert pref[0, 0, 0, 1] == 1.5
    visited = np.zeros((9, 9), bool)
    visited[0, 0] = visited[0, 1] = True
    assert np.isnan(pref[0, 0][~visited]).all()
    assert np.isnan(pref[0, 1]).all()  # robot 1: only (0, 0), still a tie
    # an exact tie between two actions is NaN too
    lrn.state_action_value[0, 0, 0, 1, 1] = lrn.state_action_value[0, 0, 0, 1, 2]
    assert np.isnan(lrn.preferred_weights()[0, 0, 0, 1])


def test_counts_clip_at_max_count():
    lrn = learner(n_robots=2, max_count=1)
    r = hand_readings(n_targets=3, targets={(0, 0, m): (0.3, 0.1 * m) for m in range(3)})
    lrn.update(r, noise=pick(0))
    np.testing.assert_array_equal(lrn.state[0, 0], [0, 1])  # 3 targets -> 1
    assert lrn.state_action_value.shape == (1, 2, 2, 2, 3)


def test_nan_exploration_is_rejected():
    with pytest.raises(ConfigError, match="exploration"):
        Scenario.preset("1t2r", learning=LearningParams(exploration=float("nan")))


def test_current_credit_rewards_the_new_state_and_its_new_action():
    # (0,0) -> (1,1) with the robot at 0.3 m: reward -1.5 + 0.005 - 0.01 = -1.505, credited
    # to Q[(1,1), action chosen there] instead of Q[(0,0), action in force before].
    lrn = learner(credit="current")
    lrn.update(hand_readings(), noise=pick(0))
    lrn.update(
        hand_readings(targets={(0, 0, 0): (0.3, 0.0)}, robots={(0, 0, 1): (0.3, 0.0)}),
        noise=pick(2),
    )
    q = lrn.state_action_value[0, 0]
    assert lrn.action[0, 0] == 2
    assert q[1, 1, 2] == pytest.approx(10 - 1.505)
    assert np.all(q[0, 0] == 10)
    assert np.count_nonzero(lrn.state_action_value != 10) == 1  # robot 1 saw nothing new


def test_unknown_credit_is_refused():
    with pytest.raises(ConfigError, match="learning.credit"):
        Scenario.preset("1t2r", learning=LearningParams(credit="next"))
