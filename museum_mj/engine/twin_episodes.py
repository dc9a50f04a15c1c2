"""Whole episodes of the kinematic twin on the compiled step (`museum_mj.engine.step`).

`run_twin_episodes` is `museum_mj.episode.run_episodes` with the kinematic backend and one of
the built-in modes, its steps run by one Warp thread per episode. What stays on the host is
what makes an episode's numbers its own: each episode's streams (`museum_mj.sim.seeding`)
draw the start poses (`museum_mj.sim.world.start_poses`), the targets' start uniforms, and
per block of `BLOCK` steps the targets' heading steps, wander's and the learner's uniforms,
exactly as the reference's `BlockNoise` refills, so an episode gives the same result alone
or in any batch. The results are the reference's `EpisodeResult`s, built by the same code
from the metric sums and, for the learner, the values, visits and the (1, 1) trace.
Not yet used by `run_episodes`, the sweep or the command-line tools.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from museum_mj.control.learner import ConcurrentLearner, LearningTrace, learned_weights
from museum_mj.engine import step as kernel
from museum_mj.engine._warp import wp
from museum_mj.engine.apf import apf_knots
from museum_mj.engine.arrays import DEVICE
from museum_mj.engine.drive import drive_law
from museum_mj.engine.geometry import square_walls
from museum_mj.engine.learner import learner_rule
from museum_mj.engine.policies import all_adjust_rule
from museum_mj.engine.world import target_walk
from museum_mj.engine.world_arrays import BLOCK, draw_block
from museum_mj.episode import EpisodeResult, episode_result
from museum_mj.metrics import EpisodeMetrics
from museum_mj.sim.limits import check_memory
from museum_mj.sim.scenario import ConfigError, Scenario
from museum_mj.sim.seeding import episode_streams
from museum_mj.sim.world import start_poses

MODES = {"apf": kernel.MODE_APF, "all-adjust": kernel.MODE_ALL_ADJUST,
         "learning": kernel.MODE_LEARNING}  # fmt: skip
BACKENDS = ("kinematic",)


def _constants(sc: Scenario) -> kernel.TwinConstants:
    c = kernel.TwinConstants()
    c.knots = apf_knots(sc.apf, sc.sensing_range)
    c.law = drive_law(sc.drive)
    c.walk = target_walk(sc)
    c.adjust = all_adjust_rule(sc.all_adjust)
    c.learn = learner_rule(sc.learning, LearningTrace.WINDOW)
    c.turn_probability = float(sc.wander.turn_probability)
    c.strength = float(sc.wander.strength)
    c.dt = float(sc.control_dt)
    c.sensing_range = float(sc.sensing_range)
    return c


def _zeros(shape: tuple[int, ...], dtype: type = wp.float64) -> wp.array:
    return wp.zeros(shape, dtype=dtype, device=DEVICE)


def _state(
    sc: Scenario, n_episodes: int, n_walls: int, steps: int, learning: bool
) -> dict[str, wp.array]:
    """The kernel's state arrays, zero or at their start values (`step_kernel`'s order)."""
    e, r, m, w = n_episodes, sc.n_robots, sc.n_targets, n_walls
    p = sc.learning
    size, n_actions = p.max_count + 1, len(p.actions)
    cells = (e, r, size * size) if learning else (e, r, 1)  # the learner's state, if used
    windows = max(steps // LearningTrace.WINDOW, 1)
    return {
        "poses": _zeros((e, r, 3)),
        "target_pos": _zeros((e, m, 2)),
        "target_heading": _zeros((e, m)),
        "target_xy": _zeros((e, r, m, 2)),
        "target_seen": _zeros((e, r, m), wp.bool),
        "robot_xy": _zeros((e, r, r, 2)),
        "robot_seen": _zeros((e, r, r), wp.bool),
        "wall_xy": _zeros((e, r, w, 2)),
        "wall_seen": _zeros((e, r, w), wp.bool),
        "wheels": _zeros((e, r, 2)),
        "push": _zeros((e, r, 2)),
        "wander_heading": _zeros((e, r)),
        "wander_vec": _zeros((e, r, 2)),
        "weights": wp.array(np.ones((e, r)), dtype=wp.float64, device=DEVICE),
        "attraction": _zeros((e, r, m)),
        "was_crowded": _zeros((e, r, m), wp.bool),
        "target_weights": wp.array(np.ones((e, r, m)), dtype=wp.float64, device=DEVICE),
        "q": wp.array(
            np.full((*cells, n_actions), float(p.initial_value)), dtype=wp.float64, device=DEVICE
        ),  # fmt: skip
        "visits": _zeros(cells, wp.int64),
        "action": _zeros((e, r), wp.int32),
        "state": _zeros((e, r, 2), wp.int32),
        "unchanged": _zeros((e, r), wp.int32),
        "steps": _zeros((e,), wp.int32),
        "terms": _zeros((e, r, 3)),
        "counts": _zeros((e, n_actions), wp.int64),
        "window_counts": _zeros((e, windows, n_actions), wp.int64),
        "window_values": _zeros((e, windows, n_actions)),
        "observers": _zeros((e, m), wp.int32),
        "waste_steps": _zeros((e,), wp.int64),
        "targets_observed_sum": _zeros((e,)),
        "free_robots_sum": _zeros((e,)),
        "unneeded_robots_sum": _zeros((e,)),
    }


def _checked(sc: Scenario, mode: str, seeds: Sequence[int], steps: int | None,
             backend: str) -> tuple[list[int], int]:  # fmt: skip
    if mode not in MODES:
        raise ConfigError(f"mode: the compiled twin runs {list(MODES)}, got {mode!r}")
    if backend not in BACKENDS:
        raise ConfigError(f"backend: the compiled twin runs {list(BACKENDS)}, got {backend!r}")
    steps = sc.steps if steps is None else steps
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ConfigError(f"steps: must be a positive integer, got {steps!r}")
    seeds = list(seeds)
    if not seeds:
        raise ValueError("seeds: need at least one episode seed")
    check_memory(sc, len(seeds))
    if mode == "learning":
        check_memory(sc, len(seeds), ConcurrentLearner.memory_bytes(sc, len(seeds)))
    return seeds, steps


def run_twin_episodes(
    scenario: Scenario,
    mode: str,
    seeds: Sequence[int],
    steps: int | None = None,
    backend: str = "kinematic",
) -> list[EpisodeResult]:
    """Run len(seeds) episodes of the kinematic twin on the compiled step; one result per
    seed, in order, equal to `run_episodes(scenario, mode, "kinematic", seeds, steps)`'s.

    Args:
        mode: "apf", "all-adjust" or "learning".
        steps: control steps (default: scenario.steps).
        backend: only "kinematic".
    Raises:
        ConfigError: another mode or backend, bad steps, or a batch too large for memory.
        ValueError: no seeds, or a negative one.
    """
    return run_twin_state(scenario, mode, seeds, steps, backend)[0]


def run_twin_state(
    scenario: Scenario,
    mode: str,
    seeds: Sequence[int],
    steps: int | None = None,
    backend: str = "kinematic",
) -> tuple[list[EpisodeResult], dict[str, np.ndarray]]:
    """`run_twin_episodes` with the kernel's final state (for the tests): "poses" (E, R, 3),
    "target_pos" (E, M, 2), "wheels" (E, R, 2) saturated, "weights" (E, R) and the rest of
    `step_kernel`'s state arrays by name."""
    sc = scenario
    seeds, steps = _checked(sc, mode, seeds, steps, backend)
    learning = mode == "learning"
    n, n_actions = len(seeds), len(sc.learning.actions)
    streams = [episode_streams(s) for s in seeds]
    walls = square_walls(sc.half_size)
    s = _state(sc, n, len(walls), steps, learning)
    s["poses"].numpy()[:] = np.stack([start_poses(sc, st.start) for st in streams])
    start = np.stack([st.targets.random((sc.n_targets, 3)) for st in streams])
    per_robot = [wp.array(sc.robot_values(k), dtype=wp.float64, device=DEVICE) for k in
                 ("wheel_radius", "axle_length", "chassis_radius", "max_wheel_speed")]  # fmt: skip
    fixed = [_constants(sc), *per_robot,
              wp.array(walls, dtype=wp.float64, device=DEVICE),
              wp.array(np.asarray(sc.learning.actions, dtype=float), dtype=wp.float64,
                       device=DEVICE),
              wp.array(start, dtype=wp.float64, device=DEVICE)]  # fmt: skip
    draws = [_zeros((n, BLOCK, sc.n_targets)), _zeros((n, BLOCK, sc.n_robots, 2)),
             _zeros((n, BLOCK, sc.n_robots, n_actions) if learning else (n, 1, 1, 1))]  # fmt: skip
    for t0 in range(0, steps, BLOCK):
        draws[0].numpy()[:] = draw_block([st.targets for st in streams], (sc.n_targets,),
                                         normal=True)  # fmt: skip
        draws[1].numpy()[:] = draw_block([st.wander for st in streams], (sc.n_robots, 2))
        if learning:
            draws[2].numpy()[:] = draw_block([st.learner for st in streams],
                                             (sc.n_robots, n_actions))  # fmt: skip
        inputs = [MODES[mode], t0, min(BLOCK, steps - t0), *fixed, *draws, *s.values()]
        wp.launch(kernel.step_kernel, dim=n, inputs=inputs, device=DEVICE)
    return _results(sc, mode, seeds, steps, s), {k: v.numpy().copy() for k, v in s.items()}


def _results(sc: Scenario, mode: str, seeds: list[int], steps: int,
             s: dict[str, wp.array]) -> list[EpisodeResult]:  # fmt: skip
    metrics = EpisodeMetrics(len(seeds), sc.n_robots, sc.n_targets, sc.control_dt)
    metrics.steps = steps
    metrics.waste_steps = s["waste_steps"].numpy().copy()
    for key in ("targets_observed_sum", "free_robots_sum", "unneeded_robots_sum"):
        setattr(metrics, key, s[key].numpy().copy())
    reports = _learner_reports(sc, steps, s) if mode == "learning" else [{} for _ in seeds]
    return [
        episode_result(
            sc, mode, "kinematic", "compiled", seeds, reports[e], metrics, None, e, steps
        )
        for e in range(len(seeds))
    ]


def _learner_reports(sc: Scenario, steps: int, s: dict[str, wp.array]) -> list[dict[str, Any]]:
    """`ConcurrentLearner.report()` from the kernel's values, visits and trace."""
    size = sc.learning.max_count + 1
    q = s["q"].numpy()
    values = q.reshape(*q.shape[:2], size, size, q.shape[-1])
    visits = s["visits"].numpy().reshape(*q.shape[:2], size, size)
    actions = np.asarray(sc.learning.actions, dtype=float)
    best = actions[values.argmax(axis=-1)]
    unique = (values == values.max(axis=-1, keepdims=True)).sum(axis=-1) == 1
    preferred = np.where((visits > 0) & unique, best, np.nan)
    done = steps // LearningTrace.WINDOW
    counts = s["window_counts"].numpy()[:, :done]
    means = s["window_values"].numpy()[:, :done]
    return [
        {
            **learned_weights(preferred[e]),
            "trace_11": {
                "window_steps": LearningTrace.WINDOW,
                "action_counts": [c.tolist() for c in counts[e]],
                "values": [[round(float(v), 4) for v in w] for w in means[e]],
            },
            "state_action_values": values[e].copy(),
        }
        for e in range(q.shape[0])
    ]
