"""The museum as a PettingZoo `ParallelEnv`: one agent per robot, on either backend.

    from museum_mj.env import MuseumParallelEnv
    env = MuseumParallelEnv(backend="kinematic", action_mode="weight", max_cycles=2000)
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

As PettingZoo's own environments do, the module offers `parallel_env(**kwargs)` (this class),
`raw_env(**kwargs)` (its AEC form, `parallel_to_aec`) and `env(**kwargs)` (the AEC form with
the order-enforcing wrapper).

Agents are `robot_0`, `robot_1`, ... (robot 0 is the fast one of a heterogeneous group).
Each agent observes only its own sensor readings (`museum_mj.sim.sensing`), as a float32
vector of `n_slots` = M + (R - 1) + W slots of three numbers each, `(x [m], y [m], seen)`:
the object's position in the robot's frame (x forward, y left) and 1.0 if it is within the
sensing range, else 0.0 (and x = y = 0). Slots, in order (`slots()` gives their ranges):
targets 0..M-1; the other robots in index order (robot i's slots skip robot i); the nearest
point of the north, south, east and west wall faces, then of each obstacle's four faces
(W = 4 in the paper's square; `museum_mj.sim.arena.wall_segments`). `state()` is the global
state for centralised critics: each robot's (x [m], y [m], yaw [rad]) in the world frame,
then each target's (x [m], y [m]).

Actions: with `action_mode="weight"` a `Discrete(A)` index into the paper's attraction
weights (`scenario.learning.actions`, 0.5, 1.0, 1.5), the robot then driven by the APF, wander
and drive law of the experiments' own loop, `museum_mj.loop.EpisodeLoop`, which
`museum_mj.episode.run_episodes` steps too (the weight policy is the agents' choice,
`ChosenWeights`; the env is a thin adapter over the loop, so an env given an experiment's
actions replays it exactly, `tests/test_loop.py`); with `action_mode="wheels"` a `Box` of
the (left, right) wheel speeds, rad/s, within the robot's own limit (faster ones are scaled
down, ratio kept, as in the backends); with `normalize_actions=True` as well, a
`Box(-1, 1)` of the same speeds as fractions of the robot's limit (the convention of
Gymnasium's MuJoCo tasks: a policy whose actions start with a standard deviation of 1 moves
the robots at once).

Rewards: the paper's per-robot terms of the step (`museum_mj.control.learner.reward_terms`,
the learner's own function) summed; `infos[agent]` holds each term (`reward_track_target`,
`reward_near_robot`, `reward_state_change`), the robot's `weight` (weight mode), whether the
step was `waste`, and the episode's metrics so far, every row key of `museum_mj.metric_table`
(`waste_steps`, `waste_time_s`, `mean_targets_observed`, `targets_observed_fraction`,
`mean_free_robots`, `mean_unneeded_robots`, and any registered metric's;
`museum_mj.metrics.EpisodeMetrics`); `reset()` returns the same keys, all zero.
Episodes never terminate; they truncate after `max_cycles` (alias `max_steps`) control steps
of 32 ms. Seeding is only through `reset(seed=...)`, which uses the seed as the episode seed
of `run_episode` (`env.episode_seed`); a `reset()` without a seed draws the next episode seed
from the last seed given (or from the OS at first).

The env can be pickled and deep-copied (vector envs, subprocesses, Ray actors), on the mujoco
backend too: the copy rebuilds its simulator from the constructor's arguments and takes over
the whole state (MuJoCo's state rows, random streams, step count, learner state), so that it
steps on exactly as the original. A renderer or viewer is not copied; the copy opens its own.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from museum_mj.control.learner import learner_state, reward_terms
from museum_mj.env_checks import (
    backend_snapshot,
    checked_seed,
    episode_limit,
    restore_backend,
    weight_indices,
    wheel_speeds,
)
from museum_mj.env_render import Rendering, check_human
from museum_mj.loop import EpisodeLoop
from museum_mj.sim.arena import wall_segments
from museum_mj.sim.backends import make_batch
from museum_mj.sim.scenario import ConfigError, Scenario, apply_overrides
from museum_mj.sim.sensing import Readings

ACTION_MODES = ("weight", "wheels")
RENDER_MODES = ("human", "rgb_array")
SLOT_FIELDS = 3  # x [m], y [m], seen
REWARD_TERMS = ("track_target", "near_robot", "state_change")


class ChosenWeights:
    """The weight policy of `action_mode="weight"`: the (E, R) weights the agents chose, which
    the environment writes into `weights` before each control step."""

    def __init__(self, scenario: Scenario, n_episodes: int, rngs: object = ()) -> None:
        self.weights = np.ones((n_episodes, scenario.n_robots))

    def update(self, readings: Readings) -> np.ndarray:
        return self.weights


def slots(n_targets: int, n_robots: int, n_walls: int = 4) -> dict[str, range]:
    """Slot ranges of an observation: {"targets", "robots" (the others), "walls"}; slot k
    occupies entries [3k, 3k + 3) of the vector; n_walls: the museum's wall faces."""
    others = n_targets + n_robots - 1
    return {
        "targets": range(n_targets),
        "robots": range(n_targets, others),
        "walls": range(others, others + n_walls),
    }


def make_scenario(
    scenario: str = "1t2r",
    group: str = "homogeneous",
    config: str | Path | Mapping[str, Any] | None = None,
) -> Scenario:
    """The preset with the overrides of `config`: a TOML path or a dict in its layout."""
    if config is None:
        return Scenario.preset(scenario, group)
    if isinstance(config, Mapping):
        return apply_overrides(dict(config), scenario, group)
    return Scenario.from_toml(config, scenario, group)


class MuseumParallelEnv(Rendering, ParallelEnv):
    """The museum problem as a PettingZoo parallel environment (see the module docstring).

    Args:
        backend: "kinematic" (the ideal twin) or "mujoco" (wheel-floor physics).
        action_mode: "weight" (Discrete over the paper's weights) or "wheels" (Box, rad/s).
        scenario, group, config: the museum, as `make_scenario`.
        max_steps, max_cycles: episode length, control steps (one of them; default 20000, the
            paper's 640 s); `max_cycles` is PettingZoo's name.
        render_mode: None, "rgb_array" (`render()` returns a (480, 640, 3) uint8 frame of the
            overview camera, `render_height` x `render_width`) or "human" (MuJoCo's live
            viewer, `museum_mj.viz.live.LiveViewer`, shown at every reset and step at
            `render_speed` times real time; `render()` returns None).
        normalize_actions: wheels mode only: actions in [-1, 1], fractions of each robot's
            top wheel speed.
    Raises:
        ConfigError: an unknown mode or backend, a bad episode length or option.
        ViewerUnavailable: render_mode "human" where no viewer window can open (one line).
    Attributes (after `reset`): `episode_seed` (replay it with `run_episode`), `steps` taken,
    `readings` (the batch-of-one `Readings` the observations come from), `scenario`, `n_slots`.
    """

    metadata = {
        "name": "museum_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": 31.25,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        backend: str = "kinematic",
        action_mode: str = "weight",
        scenario: str = "1t2r",
        group: str = "homogeneous",
        max_steps: int | None = None,
        config: str | Path | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        max_cycles: int | None = None,
        normalize_actions: bool = False,
    ) -> None:
        if action_mode not in ACTION_MODES:
            raise ConfigError(f"action_mode: must be one of {ACTION_MODES}, got {action_mode!r}")
        if render_mode not in (None, *RENDER_MODES):
            raise ConfigError(
                f"render_mode: must be None or one of {RENDER_MODES}, got {render_mode!r}"
            )
        if not isinstance(normalize_actions, bool):
            raise ConfigError(
                f"normalize_actions: must be True or False, got {normalize_actions!r}"
            )
        if normalize_actions and action_mode != "wheels":
            raise ConfigError("normalize_actions: only with action_mode='wheels'")
        self.max_steps = self.max_cycles = episode_limit(max_steps, max_cycles)
        self.scenario = sc = make_scenario(scenario, group, config)
        self.backend, self.action_mode, self.render_mode = backend, action_mode, render_mode
        self.normalize_actions = normalize_actions
        # the experiments' own loop; the agents choose the weights, or drive the wheels
        chosen = f"{__name__}:ChosenWeights" if action_mode == "weight" else None
        self._loop = EpisodeLoop(sc, chosen, make_batch(sc, backend, [0]))
        if render_mode == "human":
            check_human()
        n, m = sc.n_robots, sc.n_targets
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents: list[str] = []
        n_walls = len(wall_segments(sc.museum))
        self.n_slots = m + n - 1 + n_walls
        self.observation_spaces = {a: self._observation_space() for a in self.possible_agents}
        self.action_spaces = {a: self._action_space(i) for i, a in enumerate(self.possible_agents)}
        hx, hy = sc.museum.half
        pose_high = np.tile([hx, hy, np.pi], n)
        high = np.concatenate([pose_high, np.tile([hx, hy], m)]).astype(np.float32)
        self.state_space = spaces.Box(-high, high, dtype=np.float32)
        self._actions = np.asarray(sc.learning.actions, dtype=float)
        self._top_speed = sc.robot_values("max_wheel_speed")[:, None]  # (R, 1) rad/s
        # robot i's observation slots in its stacked readings (targets, robots, walls)
        robots = [[m + j for j in range(n) if j != i] for i in range(n)]
        self._slot_index = np.array(
            [[*range(m), *robots[i], *range(m + n, m + n + n_walls)] for i in range(n)]
        )
        self._rows = np.arange(n)[:, None]
        self._seed_source: np.random.Generator | None = None
        self.episode_seed: int | None = None
        self._renderer: Any = None
        self._viewer: Any = None

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    def _observation_space(self) -> spaces.Box:
        r = self.scenario.sensing_range
        high = np.tile(np.array([r, r, 1.0], dtype=np.float32), self.n_slots)
        low = np.tile(np.array([-r, -r, 0.0], dtype=np.float32), self.n_slots)
        return spaces.Box(low, high, dtype=np.float32)

    def _action_space(self, robot: int) -> spaces.Space:
        if self.action_mode == "weight":
            return spaces.Discrete(len(self.scenario.learning.actions))
        top = (
            1.0
            if self.normalize_actions
            else float(self.scenario.robot_values("max_wheel_speed")[robot])
        )
        return spaces.Box(-top, top, shape=(2,), dtype=np.float32)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode from `seed` (a non-negative integer); `options={"robot_poses":
        (R, 3) array}` (x [m], y [m], yaw [rad]) places the robots by hand (the backend
        checks them). Other options are ignored."""
        seed = checked_seed(seed)
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options: must be a dict or None, got {type(options).__name__}")
        poses = (options or {}).get("robot_poses")
        if poses is not None:
            poses = np.asarray(poses)[None]  # a batch of one; the backend validates the poses
        sc = self.scenario
        if seed is not None:
            source = np.random.default_rng(seed)
        elif self._seed_source is None:
            source = np.random.default_rng()
        else:  # a copy, so that a reset the backend refuses does not use up a seed
            source = copy.deepcopy(self._seed_source)
        episode_seed = seed if seed is not None else int(source.integers(2**31))
        self.readings = self._loop.reset([episode_seed], poses)
        self._seed_source, self.episode_seed = source, episode_seed
        self._state = learner_state(self.readings, sc.learning.max_count)
        self.steps = 0
        self.agents = list(self.possible_agents)
        zeros = {k: np.zeros((1, sc.n_robots)) for k in REWARD_TERMS}
        infos = self._infos(self.agents, zeros, waste=False)
        self._show()
        return self._observe(), infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """One control step with every agent's action; see the module docstring."""
        if not self.agents:
            raise RuntimeError("step(): the episode has ended (or not begun); call reset()")
        if not isinstance(actions, Mapping):
            raise TypeError(f"actions: must be a dict by agent, got {type(actions).__name__}")
        missing = set(self.agents) - set(actions)
        if missing:
            raise KeyError(f"actions: no action for {sorted(missing)}")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise KeyError(
                f"actions: unknown agents {sorted(map(str, unknown))}; agents are {self.agents}"
            )
        sc = self.scenario
        loop = self._loop
        if self.action_mode == "weight":
            chosen = weight_indices(actions, self.agents, len(self._actions))
            loop.controller.policy.weights[0] = self._actions[chosen]
            readings = loop.step()
        else:
            wheels = wheel_speeds(actions, self.agents, self.normalize_actions)
            if self.normalize_actions:
                wheels = np.clip(wheels, -1.0, 1.0) * self._top_speed
            readings = loop.step(wheels[None])
        self.readings = readings
        state = learner_state(readings, sc.learning.max_count)
        terms = reward_terms(readings, state, self._state, sc.learning)
        self._state = state
        self.steps += 1
        # summed in the learner's order, so the reward is the learner's to the last bit
        reward = (terms["track_target"] + terms["near_robot"] + terms["state_change"])[0]
        agents, done = self.agents, self.steps >= self.max_steps
        if done:
            self.agents = []
        infos = self._infos(agents, terms, waste=bool((loop.observers[0] >= 2).any()))
        self._show()
        return (
            self._observe(),
            dict(zip(agents, reward.tolist(), strict=True)),
            dict.fromkeys(agents, False),
            dict.fromkeys(agents, done),
            infos,
        )

    def _observe(self) -> dict[str, np.ndarray]:
        xy, seen = self.readings.stacked()
        obs = np.empty((self.scenario.n_robots, self.n_slots, SLOT_FIELDS), dtype=np.float32)
        obs[..., :2] = xy[0][self._rows, self._slot_index]
        obs[..., 2] = seen[0][self._rows, self._slot_index]
        flat = obs.reshape(len(obs), -1)
        return {a: flat[i] for i, a in enumerate(self.possible_agents)}

    def _infos(self, agents: list[str], terms: dict[str, np.ndarray], waste: bool) -> dict:
        per_robot = {f"reward_{k}": terms[k][0].tolist() for k in REWARD_TERMS}
        if self.action_mode == "weight":
            per_robot["weight"] = self._loop.weights[0].tolist()
        shared = {k: v[0].item() for k, v in self._loop.metrics.values().items()}
        shared["waste"] = waste
        return {
            a: {**{k: v[i] for k, v in per_robot.items()}, **shared} for i, a in enumerate(agents)
        }

    def state(self) -> np.ndarray:
        """(3 R + 2 M,) float32: each robot's x [m], y [m], yaw [rad], then each target's
        x [m], y [m], in the world frame."""
        self._require_reset("state()")
        poses = self._loop.sim.robot_poses()[0].ravel()
        targets = self._loop.sim.target_positions()[0].ravel()
        return np.concatenate([poses, targets]).astype(np.float32)

    def _require_reset(self, what: str) -> None:
        if self.episode_seed is None:
            raise RuntimeError(f"{what}: call reset() first")

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        loop = state["_loop"] = copy.copy(self._loop)  # the loop, its backend as a snapshot
        loop.sim = backend_snapshot(self._loop.sim)
        state["_renderer"] = state["_viewer"] = None  # GL contexts and windows stay here
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        loop = state["_loop"]
        loop.sim = restore_backend(state["scenario"], state["backend"], loop.sim)
        self.__dict__.update(state)


def parallel_env(**kwargs: Any) -> MuseumParallelEnv:
    """The parallel environment (PettingZoo's module-level name); kwargs as MuseumParallelEnv."""
    return MuseumParallelEnv(**kwargs)


def raw_env(**kwargs: Any) -> AECEnv:
    """The AEC form of the environment (`parallel_to_aec`, without wrappers)."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs: Any) -> AECEnv:
    """The AEC environment as PettingZoo's `env()` gives it: `raw_env` in the order-enforcing
    wrapper (the env checks its actions itself)."""
    return OrderEnforcingWrapper(raw_env(**kwargs))
