"""One loop: the PettingZoo env and `run_episodes` both step `museum_mj.loop.EpisodeLoop`, so
an env driven with the actions an experiment took replays that experiment exactly: the same
readings, rewards, states and metrics, on both backends."""

from __future__ import annotations

import numpy as np
import pytest
from policies_for_tests import RecordedWeights

from museum_mj.env import MuseumParallelEnv
from museum_mj.episode import run_episodes
from museum_mj.loop import EpisodeLoop
from museum_mj.sim.backends import make_batch
from museum_mj.sim.scenario import Scenario

RECORDED = "policies_for_tests:RecordedWeights"
STEPS = 300
# (scenario, group, seed, the reward terms that seed's episode gives within STEPS)
CASES = [
    ("1t2r", "homogeneous", 3, {"track_target"}),
    ("3t3r", "heterogeneous", 10, {"track_target", "near_robot", "state_change"}),
]


def experiment(scenario: Scenario, mode: str, backend: str, seed: int) -> tuple:
    """The reference engine's episode, its result and what it showed after every step."""
    views: list = []
    [result] = run_episodes(
        scenario, mode, backend, [seed], STEPS, record_trace=True, on_step=views.append,
        engine="reference",
    )  # fmt: skip
    return result, views


def assert_same_state(env: MuseumParallelEnv, view) -> None:
    expected = np.concatenate([view.robot_poses[0].ravel(), view.target_positions[0].ravel()])
    np.testing.assert_array_equal(env.state(), expected.astype(np.float32))


def assert_same_metrics(infos: dict, result) -> None:
    for info in infos.values():
        for key, value in result.metrics.items():
            assert info[key] == value, key


@pytest.mark.parametrize(("name", "group", "seed", "rewarded"), CASES)
def test_env_replays_an_experiment_reading_by_reading(backend_name, name, group, seed, rewarded):
    """Random weights chosen by a plug-in policy, then the same weights chosen by the env's
    agents: every reading, reward term, state, waste flag and the final metrics agree."""
    sc = Scenario.preset(name, group)
    result, views = experiment(sc, RECORDED, backend_name, seed)
    policy = RecordedWeights.instances[-1]
    env = MuseumParallelEnv(backend=backend_name, scenario=name, group=group, max_steps=STEPS)
    env.reset(seed=seed)
    np.testing.assert_array_equal(env.readings.stacked()[0], policy.seen[0][0])
    nonzero: set[str] = set()
    for k in range(STEPS):
        actions = {a: int(policy.chosen[k][0, i]) for i, a in enumerate(env.agents)}
        _, rewards, _, _, infos = env.step(actions)
        assert_same_state(env, views[k])
        assert infos["robot_0"]["waste"] == bool((views[k].observers[0] >= 2).any())
        for i, agent in enumerate(env.possible_agents):
            assert infos[agent]["weight"] == views[k].weights[0, i]
        if k + 1 < STEPS:  # the policy saw the readings of every step but the last
            xy, seen = env.readings.stacked()
            np.testing.assert_array_equal(xy, policy.seen[k + 1][0])
            np.testing.assert_array_equal(seen, policy.seen[k + 1][1])
            for i, agent in enumerate(env.possible_agents):
                terms = {t: float(v[0, i]) for t, v in policy.rewards[k].items()}
                assert {t: infos[agent][f"reward_{t}"] for t in terms} == terms
                assert rewards[agent] == sum(terms.values())
                nonzero |= {t for t, v in terms.items() if v != 0}
    assert nonzero >= rewarded  # the comparison saw these terms non-zero
    assert_same_metrics(infos, result)


@pytest.mark.parametrize(("name", "group", "seed", "rewarded"), CASES)
def test_env_replays_the_learner(backend_name, name, group, seed, rewarded):
    """The learner's weight trace, taken as the agents' actions, gives the learner's episode."""
    sc = Scenario.preset(name, group)
    result, views = experiment(sc, "learning", backend_name, seed)
    actions = list(sc.learning.actions)
    env = MuseumParallelEnv(backend=backend_name, scenario=name, group=group, max_steps=STEPS)
    env.reset(seed=seed)
    for k in range(STEPS):
        chosen = [actions.index(w) for w in result.weight_trace[k]]
        _, _, _, _, infos = env.step(dict(zip(env.agents, chosen, strict=True)))
        assert_same_state(env, views[k])
    assert len(set(result.weight_trace.ravel())) > 1  # the learner changed its weight
    assert_same_metrics(infos, result)


def test_wheels_mode_replays_the_wheel_speeds(backend_name):
    """The wheel speeds an APF episode commanded, given as the agents' wheel actions."""
    sc = Scenario.preset("1t2r")
    result, views = experiment(sc, "apf", backend_name, 3)
    env = MuseumParallelEnv(backend=backend_name, action_mode="wheels", max_steps=STEPS)
    env.reset(seed=3)
    for k in range(STEPS):  # float64 actions: the env takes the speeds as given
        wheels = views[k].wheel_speeds[0]
        _, _, _, _, infos = env.step(dict(zip(env.agents, wheels, strict=True)))
        assert_same_state(env, views[k])
    assert_same_metrics(infos, result)


def test_a_loop_driven_by_hand_is_run_episodes():
    sc = Scenario.preset("1t2r")
    loop = EpisodeLoop(sc, "learning", make_batch(sc, "kinematic", [1, 2]), trace_steps=50)
    loop.reset([1, 2])
    for _ in range(50):
        loop.step()
    by_hand = [r.summary() for r in loop.results()]
    ran = run_episodes(sc, "learning", "kinematic", [1, 2], 50, True, engine="reference")
    assert by_hand == [r.summary() for r in ran]
    for a, b in zip(loop.results(), ran, strict=True):
        np.testing.assert_array_equal(a.weight_trace, b.weight_trace)


def test_a_loop_without_a_mode_needs_wheel_speeds():
    sc = Scenario.preset("1t2r")
    loop = EpisodeLoop(sc, None, make_batch(sc, "kinematic", [0]))
    loop.reset()
    with pytest.raises(ValueError, match="needs wheel_speeds"):
        loop.step()
    loop.step(np.full((1, 2, 2), 3.0))
    assert loop.steps == 1
    np.testing.assert_array_equal(loop.weights, np.ones((1, 2)))
