"""MuseumParallelEnv as the clients of PettingZoo environments meet it: SuperSuit's vector env
on the mujoco backend, `render_mode="human"` (PettingZoo's `render_test`, under Xvfb),
Stable-Baselines3 and TorchRL (`experiments/train_env_rl.py` at a tiny size).

The library tests skip with the reason when the packages are absent (`pip install '.[rl]'`);
the viewer test skips without Xvfb (Debian package xvfb, which .ci/run installs) and runs in a
subprocess, so that GLFW and the viewer's threads stay out of the test process.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from xserver import virtual_display

from museum_mj.env import MuseumParallelEnv
from museum_mj.episode import run_episode

REPO = Path(__file__).resolve().parents[1]


def test_supersuit_vector_env_of_the_mujoco_backend_steps():
    """Two copies of the mujoco env in one SuperSuit vector (copied through cloudpickle), each
    stepping exactly as an env of its own from the same seed, across the automatic reset."""
    ss = pytest.importorskip("supersuit", reason="SuperSuit is not installed: pip install '.[rl]'")
    env = MuseumParallelEnv(backend="mujoco", max_cycles=30)
    vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0, base_class="gymnasium"
    )
    obs, _ = vec.reset(seed=5)  # copy i starts from seed 5 + i
    alone = [MuseumParallelEnv(backend="mujoco", max_cycles=30) for _ in range(2)]
    first = [e.reset(seed=5 + i)[0] for i, e in enumerate(alone)]
    np.testing.assert_array_equal(obs, [o[a] for o in first for a in env.possible_agents])
    truncated = 0
    for t in range(40):
        choice = {"robot_0": t % 3, "robot_1": (t + 1) % 3}
        obs, rewards, _, truncations, _ = vec.step(np.array(list(choice.values()) * 2))
        expected_obs, expected_rewards = [], []
        for e in alone:
            o, r, *_ = e.step(choice)
            if not e.agents:
                o, _ = e.reset()  # the next seed from the last, as the vector's copy does
            expected_obs += [o[a] for a in env.possible_agents]
            expected_rewards += [r[a] for a in env.possible_agents]
        np.testing.assert_array_equal(obs, expected_obs)
        np.testing.assert_array_equal(rewards, np.array(expected_rewards, dtype=rewards.dtype))
        truncated += int(truncations.sum())
    assert truncated == 4  # every robot of both copies, once, at step 30


def test_human_mode_without_a_display_is_one_line(monkeypatch):
    from museum_mj.viz.live import ViewerUnavailable

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ViewerUnavailable) as err:
        MuseumParallelEnv(render_mode="human")
    assert str(err.value).startswith("render_mode='human': no display (DISPLAY is unset)")
    assert "\n" not in str(err.value)


HUMAN = """
import json, time
from pettingzoo.test import render_test
from museum_mj import env as museum
from museum_mj.sim.diffdrive import free_joint_to_pose

render_test(lambda render_mode: museum.env(render_mode=render_mode, backend="mujoco",
                                           max_cycles=50))
env = museum.MuseumParallelEnv(render_mode="human", max_cycles=40)
env.render_speed = 1000.0
env.reset(seed=4)
for _ in range(20):
    env.step(dict.fromkeys(env.agents, 2))
time.sleep(0.05)  # past the viewer's refresh interval: render() shows this very state
assert env.render() is None
viewer = env._viewer
deadline = time.monotonic() + 30  # the viewer may paint from a thread of its own
while viewer.data.time != env._loop.sim.time and time.monotonic() < deadline:
    time.sleep(0.01)
with viewer.handle.lock():
    shown = free_joint_to_pose(viewer.data.qpos[viewer._free])
    shown_time = viewer.data.time
print(json.dumps({"shown": shown.tolist(), "state": env.state()[:6].tolist(),
                  "shown_time": shown_time, "time": env._loop.sim.time}))
env.close()
"""


@pytest.fixture(scope="module")
def xvfb() -> Iterator[dict[str, str]]:
    """A virtual X server for this module's tests; yields the environment that uses it."""
    with virtual_display() as env:
        yield env


def test_human_mode_passes_render_test_and_shows_the_state(xvfb, tmp_path):
    res = subprocess.run(
        [sys.executable, "-c", HUMAN],
        cwd=tmp_path,
        env=xvfb,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.splitlines()[-1])
    assert out["shown_time"] == out["time"] == 20 * 0.032
    np.testing.assert_allclose(np.ravel(out["shown"]), out["state"], atol=1e-6)


def load_script() -> object:
    path = REPO / "experiments" / "train_env_rl.py"
    spec = importlib.util.spec_from_file_location("train_env_rl", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TINY = ["--env-steps", "256", "--steps", "128", "--batch", "128", "--eval-episodes", "2"]


def check_summary(path: Path, library: str) -> None:
    """The side-by-side table: the evaluation seeds, the trained policy's waste time within
    the episode, and the paper's learner and APF as run_episode gives them on those seeds."""
    summary = json.loads(path.read_text())
    episodes = summary["episodes"]
    assert [e["seed"] for e in episodes] == [10_000, 10_001]
    sc = MuseumParallelEnv().scenario
    for e in episodes:
        assert 0.0 <= e[library] <= 128 * 0.032
        for mode in ("learning", "apf"):
            assert e[mode] == run_episode(sc, mode, "kinematic", e["seed"], 128).waste_time_s
    assert summary["mean_waste_time_s"][library] == np.mean([e[library] for e in episodes])


def test_stable_baselines3_ppo_through_supersuit(tmp_path):
    pytest.importorskip("supersuit", reason="SuperSuit is not installed: pip install '.[rl]'")
    pytest.importorskip("stable_baselines3", reason="SB3 is not installed: pip install '.[rl]'")
    assert load_script().main(["sb3", *TINY, "--out", str(tmp_path)]) == 0
    check_summary(tmp_path / "summary.json", "sb3")


@pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested using version")
@pytest.mark.filterwarnings("ignore:Creating .* is deprecated:DeprecationWarning")
def test_torchrl_ppo_through_its_pettingzoo_wrapper(tmp_path):
    pytest.importorskip("torchrl", reason="TorchRL is not installed: pip install '.[rl]'")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    for kwargs in ({}, {"backend": "mujoco", "action_mode": "wheels", "normalize_actions": True}):
        check_env_specs(PettingZooWrapper(MuseumParallelEnv(max_cycles=20, **kwargs)), seed=0)
    assert load_script().main(["torchrl", *TINY, "--out", str(tmp_path)]) == 0
    check_summary(tmp_path / "summary.json", "torchrl")
