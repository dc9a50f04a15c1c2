"""museum_mj.env: the PettingZoo API, seed and max_cycles tests, observations, rewards,
metrics, frames, copies, and the one-line refusals of bad actions, seeds and poses."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from pettingzoo import AECEnv
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test

from museum_mj import env as museum_env
from museum_mj.control.learner import ConcurrentLearner
from museum_mj.env import MuseumParallelEnv, slots
from museum_mj.episode import run_episode
from museum_mj.sim.scenario import ConfigError

MODES = ("weight", "wheels")
WASTE_SEED = 14  # 1t2r, apf: waste within 2000 steps on both backends
APF_ACTION = 1  # weight 1.0, the APF mode's


@pytest.fixture(params=MODES)
def action_mode(request: pytest.FixtureRequest) -> str:
    return request.param


def rollout(env: MuseumParallelEnv, seed: int, steps: int, poses=None) -> list:
    """Observations, rewards, infos and global states of `steps` steps of seeded random
    actions (the action spaces seeded from `seed`)."""
    obs, _ = env.reset(seed=seed, options=None if poses is None else {"robot_poses": poses})
    for i, a in enumerate(env.agents):
        env.action_space(a).seed(seed + i)
    out = [(obs, env.state())]
    for _ in range(steps):
        actions = {a: env.action_space(a).sample() for a in env.agents}
        out.append((*env.step(actions), env.state()))
    return out


def test_parallel_api(backend_name, action_mode):
    env = MuseumParallelEnv(backend=backend_name, action_mode=action_mode, max_steps=40)
    parallel_api_test(env, num_cycles=60)  # each episode truncates after 40 steps


def test_parallel_api_3t3r_heterogeneous(action_mode):
    env = MuseumParallelEnv(
        scenario="3t3r", group="heterogeneous", action_mode=action_mode, max_steps=30
    )
    parallel_api_test(env, num_cycles=40)


def test_parallel_seed(backend_name, action_mode):
    parallel_seed_test(
        lambda: MuseumParallelEnv(backend=backend_name, action_mode=action_mode, max_steps=50),
        num_cycles=50,
    )


def test_same_seed_same_episode(backend_name, action_mode):
    env = MuseumParallelEnv(backend=backend_name, action_mode=action_mode, max_steps=100)
    first, again = rollout(env, 3, 100), rollout(env, 3, 100)
    other = rollout(env, 4, 100)
    assert env.agents == []  # truncated after max_steps
    for a, b in zip(first, again, strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_equal(x, y)
    assert not np.array_equal(first[-1][-1], other[-1][-1])
    assert env.episode_seed == 4


def test_spaces_and_layout():
    env = MuseumParallelEnv(scenario="3t3r", group="heterogeneous", action_mode="wheels")
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2"]
    assert env.n_slots == 3 + 2 + 4
    assert slots(3, 3) == {"targets": range(3), "robots": range(3, 5), "walls": range(5, 9)}
    space = env.observation_space("robot_1")
    assert space.shape == (27,) and space.dtype == np.float32
    assert space.high[:3].tolist() == [0.5, 0.5, 1.0] and space.low[:3].tolist() == [-0.5, -0.5, 0]
    assert env.action_space("robot_0").high.tolist() == [13.0, 13.0]  # the fast robot
    assert env.action_space("robot_1").high.tolist() == [10.0, 10.0]
    assert env.state_space.shape == (3 * 3 + 2 * 3,)
    obs, _ = env.reset(seed=0)
    assert all(space.contains(o) for o in obs.values())
    assert env.state_space.contains(env.state())
    assert MuseumParallelEnv(action_mode="weight").action_space("robot_0").n == 3


def test_config_dict_and_toml(tmp_path):
    env = MuseumParallelEnv(config={"sensing_range": 0.6, "learning": {"actions": [0.5, 1.5]}})
    assert env.observation_space("robot_0").high[0] == np.float32(0.6)
    assert env.action_space("robot_0").n == 2
    path = tmp_path / "c.toml"
    path.write_text("[robot]\nmax_wheel_speed = 12.0\n")
    env = MuseumParallelEnv(action_mode="wheels", config=path)
    assert env.action_space("robot_1").high.tolist() == [12.0, 12.0]


def test_bad_arguments():
    with pytest.raises(ConfigError, match="action_mode"):
        MuseumParallelEnv(action_mode="torque")
    with pytest.raises(ConfigError, match="backend"):
        MuseumParallelEnv(backend="bullet")
    with pytest.raises(ConfigError, match="max_steps"):
        MuseumParallelEnv(max_steps=0)
    env = MuseumParallelEnv(max_steps=1)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=0)
    with pytest.raises(KeyError, match="robot_1"):
        env.step({"robot_0": 1})
    with pytest.raises(ValueError, match="indices"):
        env.step({"robot_0": 1, "robot_1": 3})
    env.step({"robot_0": 1, "robot_1": 1})
    with pytest.raises(RuntimeError, match="ended"):
        env.step({"robot_0": 1, "robot_1": 1})


def test_observation_masks_hand_placed():
    """Robot 0 0.2 m from the east wall facing it, robot 1 0.3 m behind and 0.3 m to its
    left facing north: each senses the other and the east wall (robot 1 at exactly 0.5 m)."""
    env = MuseumParallelEnv()
    poses = np.array([[1.8, 0.0, 0.0], [1.5, 0.3, np.pi / 2]])
    obs, _ = env.reset(seed=2, options={"robot_poses": poses})
    state = env.state()
    np.testing.assert_allclose(state[:6], poses.ravel(), atol=1e-6)
    target = state[6:8].astype(float)
    k = slots(1, 2)
    for i, agent in enumerate(env.agents):
        o = obs[agent].reshape(-1, 3)
        x, y, yaw = poses[i]
        offset = target - (x, y)
        local = [np.cos(yaw) * offset[0] + np.sin(yaw) * offset[1],
                 np.cos(yaw) * offset[1] - np.sin(yaw) * offset[0]]  # fmt: skip
        seen = np.hypot(*offset) <= 0.5
        assert o[k["targets"][0], 2] == seen
        np.testing.assert_allclose(o[0, :2], local if seen else [0, 0], atol=1e-6)
    o0, o1 = obs["robot_0"].reshape(-1, 3), obs["robot_1"].reshape(-1, 3)
    robot, (north, south, east, west) = k["robots"][0], k["walls"]
    np.testing.assert_allclose(o0[robot], [-0.3, 0.3, 1.0], atol=1e-6)
    np.testing.assert_allclose(o1[robot], [-0.3, -0.3, 1.0], atol=1e-6)
    np.testing.assert_allclose(o0[east], [0.2, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(o1[east], [0.0, -0.5, 1.0], atol=1e-6)
    for o in (o0, o1):
        np.testing.assert_array_equal(o[[north, south, west]], 0.0)


def test_rewards_are_the_learners_terms():
    """The env's reward terms against the learner's own on the same readings, robots placed
    beside the target so that every term occurs."""
    env = MuseumParallelEnv()
    env.reset(seed=5)
    target = env.state()[6:8].astype(float)
    # robot 0 beside the target, robot 1 0.7 m away on the museum's side, heading for it
    north = 1.0 if target[1] >= 0 else -1.0
    poses = np.array(
        [[*(target + (-0.3, 0.0)), 0.0], [*(target - (0.0, 0.7 * north)), north * np.pi / 2]]
    )
    env.reset(seed=5, options={"robot_poses": poses})
    learner = ConcurrentLearner(env.scenario, 1, [np.random.default_rng(0)])
    learner.update(env.readings)  # the first update only selects
    rng = np.random.default_rng(1)
    seen = {"reward_track_target": 0, "reward_near_robot": 0, "reward_state_change": 0}
    for _ in range(300):
        _, rewards, _, _, infos = env.step({a: int(rng.integers(3)) for a in env.agents})
        learner.update(env.readings)
        for i, agent in enumerate(env.possible_agents):
            terms = {f"reward_{k}": float(v[0, i]) for k, v in learner.last_reward.items()}
            assert {k: infos[agent][k] for k in terms} == terms
            assert rewards[agent] == sum(terms.values())
            for key, value in terms.items():
                seen[key] += value != 0
    assert all(seen.values()), seen


def test_metrics_match_run_episode(backend_name):
    """Always weight 1.0 is the APF mode: the same episode, so the same paper metrics."""
    steps = 2000
    env = MuseumParallelEnv(backend=backend_name, max_steps=steps)
    env.reset(seed=WASTE_SEED)
    while env.agents:
        _, _, _, _, infos = env.step(dict.fromkeys(env.agents, APF_ACTION))
    result = run_episode(env.scenario, "apf", backend_name, WASTE_SEED, steps)
    assert result.waste_steps > 0
    for info in infos.values():
        assert info["weight"] == 1.0
        for key in ("waste_steps", "waste_time_s", "mean_targets_observed"):
            assert info[key] == getattr(result, key), key
        assert info["mean_free_robots"] == result.mean_free_robots
        assert info["mean_unneeded_robots"] == result.mean_unneeded_robots


def test_wheels_mode_drives_the_robots():
    env = MuseumParallelEnv(action_mode="wheels", max_steps=10)
    poses = np.array([[-1.0, -1.0, 0.0], [1.0, 1.0, 0.0]])
    env.reset(seed=0, options={"robot_poses": poses})
    # robot 0 straight at its top speed (30 rad/s is scaled down to 10); robot 1 stands still
    actions = {"robot_0": np.array([30.0, 30.0]), "robot_1": np.zeros(2, np.float32)}
    for _ in range(10):
        env.step(actions)
    state = env.state()
    np.testing.assert_allclose(state[:3], [-1.0 + 10 * 0.032 * 0.3, -1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(state[3:6], poses[1], atol=1e-6)


def test_rgb_array_frames(backend_name):
    env = MuseumParallelEnv(backend=backend_name, render_mode="rgb_array", max_steps=20)
    env.reset(seed=1)
    first = env.render()
    assert first.shape == (env.render_height, env.render_width, 3) == (480, 640, 3)
    assert first.dtype == np.uint8
    for _ in range(20):
        env.step(dict.fromkeys(env.agents, 2))
    assert not np.array_equal(env.render(), first)  # the robots and the target moved
    env.close()


def test_no_render_mode_renders_nothing():
    with pytest.warns(UserWarning, match="render_mode is None"):
        assert MuseumParallelEnv().render() is None


def steps_of(env: MuseumParallelEnv, actions: list[dict]) -> list:
    """Observations, rewards and global states of the given steps."""
    return [(*env.step(dict(a))[:2], env.state()) for a in actions]


@pytest.mark.parametrize("action_mode", MODES)
def test_mujoco_env_pickles_and_deep_copies_mid_episode(action_mode):
    """A copy taken mid-episode steps on exactly as the original (rebuilt simulator, MuJoCo's
    state rows, random streams, wander and learner state), and apart from it."""
    env = MuseumParallelEnv(backend="mujoco", action_mode=action_mode, max_cycles=200)
    rollout(env, 7, 40)
    copies = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    rng = np.random.default_rng(1)
    if action_mode == "weight":
        actions = [{a: int(rng.integers(3)) for a in env.agents} for _ in range(60)]
    else:
        actions = [{a: rng.uniform(-10, 10, 2) for a in env.agents} for _ in range(60)]
    # the copies step first: the original's streams must not be theirs
    after = [steps_of(c, actions) for c in copies]
    original = steps_of(env, actions)
    for run in after:
        for ours, theirs in zip(original, run, strict=True):
            for x, y in zip(ours, theirs, strict=True):
                np.testing.assert_equal(x, y)
    assert [c.steps for c in copies] == [env.steps] * 2 == [100, 100]


@pytest.mark.filterwarnings("ignore:Observation numpy array is all zeros")
def test_max_cycles_and_module_level_envs():
    max_cycles_test(museum_env)
    aec = museum_env.env(max_cycles=12, action_mode="wheels")
    api_test(aec, num_cycles=20)
    assert isinstance(museum_env.raw_env(), AECEnv)
    assert museum_env.parallel_env(max_cycles=7).max_steps == 7
    assert MuseumParallelEnv(max_steps=5, max_cycles=5).max_cycles == 5
    assert MuseumParallelEnv().max_cycles == 20000
    with pytest.raises(ConfigError, match="max_cycles: PettingZoo's name for max_steps"):
        MuseumParallelEnv(max_steps=5, max_cycles=6)
    with pytest.raises(ConfigError, match="max_cycles: must be a positive integer, got True"):
        MuseumParallelEnv(max_cycles=True)


def test_normalized_wheel_actions():
    env = MuseumParallelEnv(
        scenario="1t2r", group="heterogeneous", action_mode="wheels", normalize_actions=True
    )
    space = env.action_space("robot_0")
    assert env.action_space("robot_1") == space  # the fast and the slow robot: one policy
    assert space.low.tolist() == [-1.0, -1.0] and space.high.tolist() == [1.0, 1.0]
    poses = np.array([[-1.0, -1.0, 0.0], [1.0, 1.0, np.pi]])
    env.reset(seed=0, options={"robot_poses": poses})
    for _ in range(10):  # full speed ahead, and beyond the box: clipped to it
        env.step({"robot_0": np.ones(2), "robot_1": np.full(2, 3.0)})
    state = env.state()
    # the fast robot's top wheel speed is 13 rad/s, the other's 10; wheel radius 0.03 m
    np.testing.assert_allclose(state[0], -1.0 + 10 * 0.032 * 13 * 0.03, atol=1e-6)
    np.testing.assert_allclose(state[3], 1.0 - 10 * 0.032 * 10 * 0.03, atol=1e-6)
    with pytest.raises(ConfigError, match="normalize_actions: only with action_mode='wheels'"):
        MuseumParallelEnv(normalize_actions=True)


@pytest.mark.parametrize("action_mode", MODES)
def test_reset_infos_have_the_step_keys(action_mode):
    env = MuseumParallelEnv(action_mode=action_mode)
    _, at_reset = env.reset(seed=WASTE_SEED)
    sample = {a: env.action_space(a).sample() for a in env.agents}
    _, _, _, _, at_step = env.step(sample)
    assert set(at_reset) == set(at_step) == set(env.possible_agents)
    for agent, info in at_reset.items():
        assert info.keys() == at_step[agent].keys()
        assert info.pop("weight", 1.0) == 1.0  # the weight in force before any choice
        assert not any(info.values()), info  # terms, metrics and waste: zero


BAD_ACTIONS = {
    "shape (1,) weight": ("weight", np.array([1]), "got an array of shape (1,) and dtype int64"),
    "True as a weight": ("weight", True, "a weight is one integer index 0..2, got True"),
    "float weight": ("weight", 1.0, "a weight is one integer index 0..2, got 1.0"),
    "weight out of range": ("weight", -1, "weights are indices 0..2, got -1"),
    "True as wheels": ("wheels", True, "wheels take two numbers (left, right), rad/s, got True"),
    "three wheels": ("wheels", np.zeros(3), "wheels take two numbers"),
    "text wheels": ("wheels", ["1", "2"], "wheels take two numbers"),
    "ragged wheels": ("wheels", [1.0, [2.0, 3.0]], "got [1.0, [2.0, 3.0]]"),
    "big array": ("wheels", np.zeros((20, 20)), "got an array of shape (20, 20) and dtype float64"),
    "NaN wheels": ("wheels", np.array([np.nan, 1.0]), "wheel speeds must be finite"),
}  # fmt: skip


@pytest.mark.parametrize("case", BAD_ACTIONS)
def test_bad_action_is_one_line_naming_the_agent(case):
    mode, bad, message = BAD_ACTIONS[case]
    env = MuseumParallelEnv(action_mode=mode)
    env.reset(seed=0)
    good = env.action_space("robot_0").sample()
    with pytest.raises(ValueError) as err:
        env.step({"robot_0": good, "robot_1": bad})
    assert str(err.value).startswith("actions['robot_1']: ") and message in str(err.value)
    assert "\n" not in str(err.value)
    assert env.steps == 0  # nothing stepped


def test_unknown_agents_and_bad_seeds_are_refused():
    env = MuseumParallelEnv()
    env.reset(seed=0)
    with pytest.raises(KeyError, match=r"unknown agents \['robot_2'\]; agents are"):
        env.step({"robot_0": 1, "robot_1": 1, "robot_2": 1})
    with pytest.raises(TypeError, match="actions: must be a dict by agent, got list"):
        env.step([1, 1])
    for seed in (True, -1, 1.5, "3", np.bool_(False)):
        with pytest.raises(ValueError, match="seed: must be a non-negative integer or None, got"):
            env.reset(seed=seed)
    assert env.episode_seed == 0 and env.steps == 0  # the refused resets changed nothing
    env.reset(seed=np.int64(2**40))
    assert env.episode_seed == 2**40
    with pytest.raises(ValueError, match="options: must be a dict or None, got str"):
        env.reset(seed=0, options="robot_poses")


def test_nan_start_poses_are_refused_by_the_backend():
    """The env passes robot_poses to the backend, whose check refuses them (one line)."""
    env = MuseumParallelEnv()
    poses = np.array([[np.nan, 0.0, 0.0], [1.0, 1.0, 0.0]])
    with pytest.raises(ConfigError, match="robot_poses: episode 0 robot 0 has a non-finite pose"):
        env.reset(seed=0, options={"robot_poses": poses})
    assert env.agents == [] and env.episode_seed is None
    env.reset(seed=3)
    with pytest.raises(ConfigError, match="robot_poses: episode 0 robot 0 has a non-finite pose"):
        env.reset(options={"robot_poses": poses})
    env.reset()  # the refused reset used up no seed: the next is the one after seed 3
    assert env.episode_seed == int(np.random.default_rng(3).integers(2**31))
