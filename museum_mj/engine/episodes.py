"""Whole episodes on the compiled engine: `run_episodes(..., engine="compiled")`.

What stays on the host is what makes an episode's numbers its own: each episode's streams
(`museum_mj.sim.seeding`) draw the start poses (`museum_mj.sim.world.start_poses`), the
targets' start uniforms and, per block of `BLOCK` steps, the targets' heading steps, wander's
and the learner's uniforms, exactly as the reference's `BlockNoise` refills; so an episode
gives the same result alone or in any batch, and the same as the reference engine.

Two ways to run (`museum_mj.engine.step`):

- the kinematic twin by name, without per-step hooks: in lanes (`LANES_PER_THREAD` shares
  of the episodes per thread, `museum_mj.sim.lanes`), a lane's step being its next block of
  draws and one `step_kernel` launch for that block, with no barrier between the lanes;
- MuJoCo without per-step hooks: in lanes (`engine.lanes`), contiguous shares of the batch
  each on a one-thread MuJoCo C batch of its own, stepped by the threads of MuJoCo's pool
  with no barrier between them, a lane's step being its next block of draws and one launch
  of `lane_block_kernel`, which calls the lane's physics itself;
- any other backend (a batch passed in), MuJoCo with `record_trace`, `on_step` or `until`,
  or the twin with `record_trace` or `on_step`: per step `act_kernel`, then the backend's
  physics with those wheels and targets, then `observe_kernel` on its poses.
  On MuJoCo the kernels write the commands into MuJoCo's ctrl and mocap, read the poses from
  its qpos and flag what its checks would refuse, in place (`engine.state.Link`,
  `MujocoBackend.step_written`, and in lanes `lane_block_kernel`); other backends go through
  `BatchBackend.step_with` and `robot_poses`. Launches are recorded once and replayed; the
  step's number and MuJoCo's clock reach them through arrays the host writes in place, and
  on Warp's CPU device the host reads and writes the engine's state in place.

Host threads (`engine.shares.kernel_threads`: by default one per core for the twin's
blocks, one for launches made every step) take the twin's lanes; outside lanes every launch
is split into contiguous shares of the episodes, one per thread (`engine.shares`). The
results depend neither on the threads nor on the lanes.

The results are the reference's `EpisodeResult`s, built by the same code from the metric
sums and, for the learner, its values, visits and (1, 1) trace.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from museum_mj.control.learner import (
    ConcurrentLearner,
    LearningTrace,
    learned_weights,
    preferred_weights,
)
from museum_mj.engine import state as st
from museum_mj.engine import step as kernel
from museum_mj.engine._warp import wp
from museum_mj.engine.arrays import DEVICE
from museum_mj.engine.lanes import run_lanes
from museum_mj.engine.shares import Shares, kernel_threads
from museum_mj.engine.world_arrays import BLOCK
from museum_mj.engine.world_arrays import blocks as draw_blocks
from museum_mj.metric_table import check_compiled
from museum_mj.metrics import EpisodeMetrics
from museum_mj.outcome import EpisodeResult, StepView, episode_result
from museum_mj.sim import backend_table
from museum_mj.sim.arena import wall_segments
from museum_mj.sim.backends import BatchBackend, make_batch
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.lanes import lane_bounds, step_lanes
from museum_mj.sim.limits import check_memory, check_steps
from museum_mj.sim.scenario import ConfigError, Scenario
from museum_mj.sim.seeding import episode_streams
from museum_mj.sim.targets import start_uniforms
from museum_mj.sim.world import check_start_poses, start_poses

MODES = {"apf": kernel.MODE_APF, "all-adjust": kernel.MODE_ALL_ADJUST,
         "learning": kernel.MODE_LEARNING}  # fmt: skip


def run_compiled_episodes(
    scenario: Scenario,
    mode: str,
    backend: str | BatchBackend,
    seeds: Sequence[int],
    steps: int | None = None,
    record_trace: bool = False,
    on_step: Callable[[StepView], None] | None = None,
    threads: int | None = None,
) -> list[EpisodeResult]:
    """`museum_mj.episode.run_episodes` with `engine="compiled"`: the same arguments and the
    same results, field for field, but `engine`; `threads` as there (`kernel_threads`).

    Raises:
        ConfigError: a mode other than the built-in three, an unknown backend, bad steps, or
            a batch too large for memory.
        ValueError: no seeds, or a negative one.
    """
    return _run(scenario, mode, backend, seeds, steps, record_trace, on_step, threads)[0]


def run_compiled_state(
    scenario: Scenario,
    mode: str,
    backend: str | BatchBackend,
    seeds: Sequence[int],
    steps: int | None = None,
    record_trace: bool = False,
    on_step: Callable[[StepView], None] | None = None,
    threads: int | None = None,
) -> tuple[list[EpisodeResult], dict[str, np.ndarray]]:
    """`run_compiled_episodes` and the final `engine.state.Episodes` arrays by name (for the
    tests): "poses" (E, R, 3), "target_pos" (E, M, 2), "wheels" (E, R, 2) saturated, ..."""
    results, s = _run(scenario, mode, backend, seeds, steps, record_trace, on_step, threads)
    return results, st.as_numpy(s)


def _run(
    scenario: Scenario,
    mode: str,
    backend: str | BatchBackend,
    seeds: Sequence[int],
    steps: int | None = None,
    record_trace: bool = False,
    on_step: Callable[[StepView], None] | None = None,
    threads: int | None = None,
) -> tuple[list[EpisodeResult], st.Episodes]:
    """The episodes' results and the engine's final state (its arrays, not copied)."""
    sc = scenario
    seeds, steps = _checked(sc, mode, seeds, steps)
    sim: BatchBackend | None = None
    if isinstance(backend, BatchBackend):
        sim = backend
        sim.reset(seeds)
    elif backend != backend_table.twin():  # the twin itself runs in the kernels
        sim = make_batch(sc, backend, seeds)
    # in blocks: the twin, and MuJoCo in its lanes (on MuJoCo's threads), when nothing is
    # asked of each step
    blocks = (sim is None or isinstance(sim, MujocoBackend)) and not record_trace
    blocks = blocks and on_step is None
    # the twin's block kernel walks one episode's steps; everything else, MuJoCo's lanes
    # too, one step of every episode
    step_major = not blocks or sim is not None
    threads = kernel_threads(len(seeds), threads, per_step=step_major)
    learning = mode == "learning"
    poses = sim.robot_poses() if sim else None
    c, d, s, streams = _prepare(sc, seeds, steps, learning, poses, step_major)
    args = (sc, MODES[mode], steps, c, d, s, streams, learning)
    trace = None
    if blocks and sim is None:
        _run_blocks(*args, threads)
    elif blocks:
        run_lanes(*args, sim)
    else:
        trace = _run_stepwise(*args, sim, record_trace, on_step, threads=threads)
    name = "kinematic" if sim is None else sim.name
    return _results(sc, mode, name, seeds, steps, s, trace), s


def run_fixed_weights(
    scenario: Scenario,
    backend: str,
    seeds: Sequence[int],
    weights: np.ndarray,
    robot_poses: np.ndarray,
    steps: int,
    until: Callable[[int, dict[str, np.ndarray]], bool],
) -> None:
    """Episodes whose robots hold fixed attraction weights, from explicit start poses, one
    step at a time (the encounter experiment, `museum_mj.lab.encounters`).

    Everything else is as in every run: each episode's streams place its targets and draw
    the targets' walk and wander, and the controllers are the APF's (`MODE_FIXED`: no weight
    policy). After step t, `until(t, views)` gets the engine's arrays in place: "poses"
    (E, R, 3) m and rad, "target_pos" (E, M, 2) m, "target_seen" (E, R, M), "robot_seen"
    (E, R, R), the readings after the step (read them, do not keep them); the run stops when
    it returns True, or after `steps`.

    Args:
        backend: a registered backend's name (the twin runs in the kernels).
        weights: (E, R) each robot's attraction weight, finite and >= 0.
        robot_poses: (E, R, 3) start poses, x [m], y [m], yaw [rad] (`sim.world.check_start_poses`).

    Raises:
        ConfigError: bad steps, weights or poses, an unknown backend, a batch too large.
    """
    sc = scenario
    seeds, steps = _checked(sc, "apf", seeds, steps)
    w = np.asarray(weights, dtype=float)
    if w.shape != (len(seeds), sc.n_robots) or not np.isfinite(w).all() or (w < 0).any():
        raise ConfigError(
            f"weights: need finite weights >= 0 of shape {(len(seeds), sc.n_robots)}, got {w.shape}"
        )
    poses = np.asarray(robot_poses, dtype=float)
    if poses.shape != (len(seeds), sc.n_robots, 3):
        raise ConfigError(
            f"robot_poses: need shape {(len(seeds), sc.n_robots, 3)}, got {poses.shape}"
        )
    check_start_poses(sc, poses)
    sim = None
    if backend != backend_table.twin():
        sim = make_batch(sc, backend, seeds)
        sim.reset(seeds, robot_poses=poses)
    c, d, s, streams = _prepare(sc, seeds, steps, False, poses, step_major=True)
    s.weights.numpy()[:] = w
    _run_stepwise(sc, kernel.MODE_FIXED, steps, c, d, s, streams, False, sim, False, None, until,
                  kernel_threads(len(seeds), per_step=True))  # fmt: skip


def _prepare(sc: Scenario, seeds: list[int], steps: int, learning: bool,
             poses: np.ndarray | None, step_major: bool) -> tuple:  # fmt: skip
    """The engine's `Constants`, `Draws` (`step_major` for launches of one step, see
    `engine.state.draws`) and `Episodes` at the start, and each episode's streams; poses
    (E, R, 3) None: drawn from the streams (`sim.world.start_poses`)."""
    streams = [episode_streams(s) for s in seeds]
    if poses is None:
        poses = np.stack([start_poses(sc, x.start) for x in streams])
    walls = wall_segments(sc.museum)
    start = np.stack([start_uniforms(sc, x.targets) for x in streams])
    c = st.constants(sc, walls, start)
    d = st.draws(sc, len(seeds), learning, step_major)
    s = st.episodes(sc, len(seeds), len(walls), steps, learning)
    s.poses.numpy()[:] = poses
    return c, d, s, streams


def _checked(sc: Scenario, mode: str, seeds: Sequence[int],
             steps: int | None) -> tuple[list[int], int]:  # fmt: skip
    if mode not in MODES:
        raise ConfigError(f"mode: the compiled engine runs {list(MODES)}, got {mode!r}")
    steps = check_steps(sc.steps if steps is None else steps)
    seeds = list(seeds)
    if not seeds:
        raise ValueError("seeds: need at least one episode seed")
    check_memory(sc, len(seeds))
    if mode == "learning":
        check_memory(sc, len(seeds), ConcurrentLearner.memory_bytes(sc, len(seeds)))
    return seeds, steps


LANES_PER_THREAD = 4  # the twin's lanes per thread: a lane's step (one block) is long


def _run_blocks(sc: Scenario, mode: int, steps: int, c: st.Constants, d: st.Draws,
                s: st.Episodes, streams: list, learning: bool, threads: int) -> None:  # fmt: skip
    """The twin alone, in lanes (`museum_mj.sim.lanes`): `LANES_PER_THREAD` contiguous
    shares of the episodes per thread, a lane's step being its next block of steps: its
    episodes' draws for the block into their rows of `d`, then one launch of `step_kernel`
    on them. Each thread takes the lane furthest behind, so no thread waits for another at
    the end of a block, and the draws run on every thread beside the other lanes' kernels."""
    blocks = draw_blocks(steps)
    bounds = lane_bounds(len(streams), threads * LANES_PER_THREAD)
    launches = [wp.launch(kernel.step_kernel, dim=n, device=DEVICE, record_cmd=True,
                          inputs=[mode, 0, 0, 1, first, c, d, s])
                for first, n in bounds]  # fmt: skip

    def step(i: int, b: int) -> None:
        first, n = bounds[i]
        st.draw_into(d, sc, streams[first : first + n], learning, first)
        t0, n_steps = blocks[b]
        launches[i].set_param_at_index(1, t0)
        launches[i].set_param_at_index(3, n_steps)
        launches[i].launch()

    step_lanes(len(bounds), threads, len(blocks), step)


def _run_stepwise(
    sc: Scenario, mode: int, steps: int, c: st.Constants, d: st.Draws, s: st.Episodes,
    streams: list, learning: bool, sim: BatchBackend | None, record_trace: bool,
    on_step: Callable[[StepView], None] | None,
    until: Callable[[int, dict[str, np.ndarray]], bool] | None = None, threads: int = 1,
) -> np.ndarray | None:  # fmt: skip
    """One step at a time: the twin in the kernel (sim None) or the backend's physics on
    the host between act and observe, each kernel launched by `threads` threads on their
    shares of the episodes; the (steps, E, R) weight trace if asked for; stops early when
    `until(t, views)` is True (`run_fixed_weights`)."""
    n = len(streams)
    linked = isinstance(sim, MujocoBackend)  # the kernels read and write MuJoCo's arrays
    # a backend whose worlds take Warp arrays (MuJoCo Warp) steps on the engine's own arrays
    on_arrays = sim is not None and hasattr(sim, "step_arrays")
    trace = np.empty((steps, n, sc.n_robots), np.float32) if record_trace else None
    link = st.link(sim.bound_arrays() if linked else None)
    tick = wp.zeros(2, dtype=wp.int32, device=DEVICE)  # step t, its index in the draw block
    clock = wp.zeros(1, dtype=wp.float64, device=DEVICE)  # s, MuJoCo's time after the step
    ticks, clocks, flagged = tick.numpy(), clock.numpy(), link.flagged.numpy()  # in place
    keys = ("poses", "target_pos", "weights", "target_seen", "robot_seen", "wheels")
    views = {key: getattr(s, key).numpy() for key in keys}  # in place
    with Shares(n, threads) as shares:
        if sim is None:
            act = shares.record(kernel.step_kernel, lambda e0: [mode, 0, 0, 1, e0, c, d, s])
        else:
            act = shares.record(kernel.act_kernel,
                                lambda e0: [mode, tick, e0, linked, c, d, s, link])  # fmt: skip
            observe = shares.record(kernel.observe_kernel,
                                    lambda e0: [linked, clock, e0, c, s, link])  # fmt: skip

        def observe_flagged(now: float) -> bool:
            """The observe kernel after MuJoCo's step: is an episode flagged at `now` s?"""
            clocks[0] = now
            shares.launch(observe)
            return bool(flagged[0])

        for t in range(steps):
            if t % BLOCK == 0:
                st.draw_into(d, sc, streams, learning)
            ticks[:] = t, t % BLOCK
            if sim is None:  # the twin's step_kernel takes them as parameters
                for launch in act:
                    launch.set_param_at_index(1, t)
                    launch.set_param_at_index(2, t % BLOCK)
            shares.launch(act)
            if trace is not None:
                trace[t] = views["weights"]
            if linked:
                sim.step_written(views["wheels"].copy(), views["target_pos"].copy(),
                                 observe_flagged)  # fmt: skip
            elif on_arrays:
                sim.step_arrays(s.wheels, s.target_pos, s.poses)
                shares.launch(observe)
            elif sim is not None:
                sim.step_with(views["wheels"].copy(), views["target_pos"].copy())
                views["poses"][:] = sim.robot_poses()
                shares.launch(observe)
            if on_step is not None:
                on_step(StepView(t, (t + 1) * sc.control_dt, views["poses"].copy(),
                                 views["target_pos"].copy(), views["weights"].copy(),
                                 views["target_seen"].sum(axis=1),
                                 views["wheels"].copy()))  # fmt: skip
            if until is not None and until(t, views):
                break
        return trace


def _results(sc: Scenario, mode: str, backend: str, seeds: list[int], steps: int,
             s: st.Episodes, trace: np.ndarray | None) -> list[EpisodeResult]:  # fmt: skip
    """The results from the kernels' metric sums (`Episodes.<sum_key>` of every metric of
    `museum_mj.metric_table`) and, for the learner, its values.

    A metric registered at run time has no kernel accumulator, so its sums are not here:
    refused (`metric_table.check_compiled`, a ConfigError naming the metric and
    `--engine reference`) rather than rows without it. `resolve_engine` refuses the same
    before anything runs; this is the guard of direct calls.
    """
    check_compiled()
    metrics = EpisodeMetrics(len(seeds), sc.n_robots, sc.n_targets, sc.control_dt)
    metrics.steps = steps
    for m in metrics.table:
        metrics.sums[m.sum_key] = getattr(s, m.sum_key).numpy().copy()
    reports = _learner_reports(sc, steps, s) if mode == "learning" else [{} for _ in seeds]
    return [
        episode_result(sc, mode, backend, "compiled", seeds, reports[e], metrics, trace, e, steps)
        for e in range(len(seeds))
    ]


def _learner_reports(sc: Scenario, steps: int, s: st.Episodes) -> list[dict[str, Any]]:
    """`ConcurrentLearner.report()` from the kernel's values, visits and trace."""
    size = sc.learning.max_count + 1
    q = s.q.numpy()
    values = q.reshape(*q.shape[:2], size, size, q.shape[-1])
    visits = s.visits.numpy().reshape(*q.shape[:2], size, size)
    actions = np.asarray(sc.learning.actions, dtype=float)
    preferred = preferred_weights(values, visits, actions)
    done = steps // LearningTrace.WINDOW
    counts = s.window_counts.numpy()[:, :done]
    means = s.window_values.numpy()[:, :done]
    return [
        {
            **learned_weights(preferred[e]),
            "trace_11": LearningTrace.as_json(counts[e], means[e]),
            "state_action_values": values[e].copy(),
        }
        for e in range(q.shape[0])
    ]
