"""The bench's MuJoCo section: each engine's learning pipeline on `mujoco.batch`, and raw
physics measured on the pipeline's own motion.

Raw batched physics under made-up controls (say, every wheel at half speed) makes other
contacts than the robots' own motion, so its rate is no fair denominator. Here the 3t3r
pipeline runs once recording every step's wheel speeds and target positions (`on_step`);
the replay then steps a fresh `MujocoBackend` of the same seeds (the same start state) with
those commands and no controller: per control step `write_commands` and `step_physics`
only. It runs three ways: on one batch stepped by MuJoCo's own pool ("2_threads"), in lanes
stepped from the host ("2_lanes": each thread steps its own share of the episodes on a
one-thread batch, `MujocoBackend.lanes`, with no barrier between them), and in lanes of
blocks whose physics compiled code calls ("2_lanes_blocks", `replay_blocks`: the compiled
pipeline's own loop less its controllers). All end on the pipeline's very poses (reported as
"same_trajectory"), so pipeline / replay, against the fastest of the three ways (the lowest
median time, `fastest_way`), is what the controllers, checks and bookkeeping cost on top of
MuJoCo, on the same batch size and threads. The rounds run the replays and the pipelines in
one order, then in the reverse, so that a drift of the machine within a round cancels.
Thread scaling is the one-batch replay's, on 1 and 2 threads, and the compiled pipeline's
own.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

from museum_mj.episode import StepView
from museum_mj.lab.bench_twin import (
    SCENARIOS,
    _vs,
    alternate_seconds,
    alternate_times,
    check_equal,
    paired_ratio,
    rates,
    wall_time,
)
from museum_mj.sim.backends import mujoco_lanes
from museum_mj.sim.lanes import step_lanes
from museum_mj.sim.scenario import Scenario

THREADS = 2  # the pipeline's and the replay's; the replay also runs on 1 for the scaling


class Recorder:
    """An `on_step` observer keeping each step's commands and the last step's poses."""

    def __init__(self, sc: Scenario, n_episodes: int, steps: int):
        self.wheels = np.empty((steps, n_episodes, sc.n_robots, 2))
        self.targets = np.empty((steps, n_episodes, sc.n_targets, 2))
        self.poses: np.ndarray | None = None

    def __call__(self, view: StepView) -> None:
        self.wheels[view.step] = view.wheel_speeds
        self.targets[view.step] = view.target_positions
        self.poses = view.robot_poses


def replay(sim: Any, rec: Recorder, steps: int) -> float:
    """Wall time, s, of `steps` control steps of `sim` (a `MujocoBackend`) under the recorded
    commands, physics only, from its reset to its seeds' start (a run's, as the pipeline's)."""
    t0 = time.perf_counter()
    sim.reset()
    for k in range(steps):
        sim.write_commands(rec.wheels[k], rec.targets[k])
        sim.step_physics()
    return time.perf_counter() - t0


def replay_lanes(sim: Any, rec: Recorder, steps: int) -> float:
    """`replay` in lanes, as the compiled pipeline runs: wall time, s, of `LANES_PER_THREAD`
    lanes per thread of `sim` (`sim.nthread` threads) stepping their episodes under the
    recorded commands (`museum_mj.sim.lanes.step_lanes`), physics only, from the reset on
    (`replay`)."""
    t0 = time.perf_counter()
    sim.reset()
    k = sim.nthread * mujoco_lanes.LANES_PER_THREAD
    with sim.lanes(k, rec.wheels[-1], rec.targets[-1]) as lanes:
        rows = [slice(lane.first, lane.first + lane.n) for lane in lanes]

        def step(i: int, t: int) -> None:
            lanes[i].write_commands(rec.wheels[t, rows[i]], rec.targets[t, rows[i]])
            lanes[i].step_physics()

        step_lanes(len(lanes), sim.nthread, steps, step)
        for lane in lanes:
            lane.step_count += steps
    return time.perf_counter() - t0


def replay_blocks(sim: Any, rec: Recorder, steps: int) -> float:
    """`replay_lanes` a block of `BLOCK` control steps per launch, each lane's physics
    called from compiled code (`museum_mj.engine.replay.replay_block_kernel`), as the
    compiled pipeline's lanes run: wall time, s, physics only, from the reset on (`replay`;
    the recorded commands copied into Warp arrays before)."""
    from museum_mj.engine import state as st
    from museum_mj.engine._warp import wp
    from museum_mj.engine.arrays import DEVICE
    from museum_mj.engine.lanes import lane_physics
    from museum_mj.engine.replay import replay_block_kernel
    from museum_mj.engine.shares import packed
    from museum_mj.engine.world_arrays import blocks as draw_blocks

    commands = [wp.array(a[:steps], dtype=wp.float64, device=DEVICE)
                for a in (rec.wheels, rec.targets)]  # fmt: skip
    t0 = time.perf_counter()
    sim.reset()
    k = sim.nthread * mujoco_lanes.LANES_PER_THREAD
    blocks = draw_blocks(steps)
    stopped = wp.full(1, -1, dtype=wp.int32, device=DEVICE)  # every lane's: MuJoCo raised
    with sim.lanes(k, rec.wheels[-1], rec.targets[-1]) as lanes:
        launches = []
        for lane in lanes:
            tick = wp.zeros(2, dtype=wp.int32, device=DEVICE)
            inputs = [tick, *commands, st.link(lane.bound_arrays()), lane_physics(lane), stopped]
            launch = wp.launch(replay_block_kernel, dim=1, device=DEVICE,
                               record_cmd=True, inputs=inputs)  # fmt: skip
            launches.append((tick.numpy(), packed(launch)))

        def step(i: int, b: int) -> None:
            ticks, launch = launches[i]
            ticks[:] = blocks[b]
            launch()

        step_lanes(len(lanes), sim.nthread, len(blocks), step)
        for lane in lanes:
            lane.step_count += steps
    seconds = time.perf_counter() - t0
    if (stopped.numpy() >= 0).any():
        raise RuntimeError("MuJoCo raised in the replay of the pipeline's own commands")
    return seconds


def idle_physics(sim: Any, sc: Scenario, seeds: list[int]) -> None:
    """Make every lane of `sim` (a `MujocoBackend`, its lanes made here by a short run) step
    no physics: its kernel calls a function that adds the steps' time to its simulations'
    clocks and nothing more, so the checks pass and the robots stand still, while the
    controllers, the draws and a run's fixed costs run in full."""
    from museum_mj.episode import run_episodes

    run_episodes(sc, "learning", sim, seeds, 2, engine="compiled")
    for lane in sim._lanes:
        clock = lane.batch.bind("time")

        def tick(batch: int, status: int, nstatus: int, nstep: int, stage: int,
                 clock: np.ndarray = clock) -> int:  # fmt: skip
            clock[:] += nstep * sim._physics_dt
            return 0

        lane.step_through(tick)


def compiled_pipeline(sc: Scenario, sim: Any, seeds: list[int], steps: int) -> Callable[[], float]:
    """The compiled pipeline's learning run of `steps` control steps on `sim` (a
    `MujocoBackend`) as a timed entry: its wall time, s."""
    from museum_mj.episode import run_episodes

    return partial(wall_time, partial(run_episodes, sc, "learning", sim, seeds, steps,
                                      engine="compiled"))  # fmt: skip


def fastest_way(times: dict[str, Sequence[float]]) -> str:
    """The replay way of the lowest median time over the rounds: the raw physics the
    pipeline is measured against, one way for every round. (Each round's fastest of three
    would pick the luckiest of three noisy runs and understate the ratio.)"""
    return min(times, key=lambda k: float(np.median(times[k])))


def mujoco_engines(engines: Sequence[str], batch: int, steps: int, repeats: int) -> dict[str, Any]:
    """Both scenarios in learning mode on mujoco, each engine, and the 3t3r replay.

    Args:
        engines: from `museum_mj.episode.ENGINES`; batch: episodes; steps: control steps per
            run (the 1-thread replay runs half); repeats: rounds, timed alternately.
    Returns: the "mujoco" section of the bench's JSON: rates in episode-steps/s of one
        process on `THREADS` threads, "replay" {"control_steps_per_s" on 1 and 2 threads of
        one batch, in lanes and in lanes of blocks, "thread_scaling", "same_trajectory"},
        "pipeline_to_replay_ratio" per engine against the fastest replay way
        (`fastest_way`, named in "replay"'s "fastest"), and
        "pipeline_to_batch_replay_ratio" against the one-batch replay, and
        "pipeline_thread_scaling": the compiled 3t3r pipeline on 2 MuJoCo threads over 1
        (None without the compiled engine), and "controllers_share": the compiled 3t3r
        pipeline's controllers alone (`idle_physics`) over the pipeline, in time (None
        without the compiled engine); the ratios are medians of each round's ratio,
        `paired_ratio`.
    Raises:
        EngineMismatch: the engines' results differ on a scenario.
    """
    from museum_mj.episode import run_episodes
    from museum_mj.sim.backends.mujoco import MujocoBackend

    seeds, half = list(range(batch)), max(1, steps // 2)
    rated: dict[str, dict[str, float]] = {}
    for name in SCENARIOS:
        sc = Scenario.preset(name)
        sim = MujocoBackend(sc, seeds, THREADS)
        runs = {e: partial(run_episodes, sc, "learning", sim, seeds, steps, engine=e)
                for e in engines}  # fmt: skip
        rec = Recorder(sc, batch, steps)
        first = {e: run_episodes(sc, "learning", sim, seeds, steps, engine=e,
                                 on_step=rec if k == 0 else None)
                 for k, e in enumerate(engines)}  # fmt: skip
        check_equal(first, f"{name} learning, mujoco, batch of {batch}")
        if name != "3t3r":
            rated[name] = rates(alternate_times(runs, repeats), batch * steps)
            continue
        one, two = MujocoBackend(sc, seeds, 1), MujocoBackend(sc, seeds, THREADS)
        same = rec.poses is not None
        for timed in (replay, replay_lanes, replay_blocks):  # warm-ups; do they retrace?
            timed(two, rec, steps)
            same = same and np.array_equal(two.robot_poses(), rec.poses)
        replays = {"2": partial(replay, two, rec, steps),
                   "lanes": partial(replay_lanes, two, rec, steps),
                   "blocks": partial(replay_blocks, two, rec, steps),
                   "1": partial(replay, one, rec, half)}  # fmt: skip
        if "compiled" in engines:  # the compiled pipeline on one MuJoCo thread: its scaling
            replays["pipeline_1"] = compiled_pipeline(sc, one, seeds, half)
            idle = MujocoBackend(sc, seeds, THREADS)  # the controllers alone
            idle_physics(idle, sc, seeds)
            replays["controllers"] = compiled_pipeline(sc, idle, seeds, steps)
        pipelines = {e: partial(wall_time, run) for e, run in runs.items()}
        times = alternate_seconds({**replays, **pipelines}, repeats)  # replays time themselves
        batch_times, lane_times = times.pop("2"), times.pop("lanes")
        block_times = times.pop("blocks")
        one_thread, pipeline_1 = times.pop("1"), times.pop("pipeline_1", None)
        controllers = times.pop("controllers", None)
        share = None if controllers is None else paired_ratio(controllers, times["compiled"])
        pipeline_scaling = None if pipeline_1 is None else (
            steps / half * paired_ratio(pipeline_1, times["compiled"]))  # fmt: skip
        raw = {"1_thread": batch * half / float(np.median(one_thread)),
               "2_threads": batch * steps / float(np.median(batch_times)),
               "2_lanes": batch * steps / float(np.median(lane_times)),
               "2_lanes_blocks": batch * steps / float(np.median(block_times))}  # fmt: skip
        scaling = steps / half * paired_ratio(one_thread, batch_times)
        rated[name] = rates(times, batch * steps)
        ways = {"2_threads": batch_times, "2_lanes": lane_times, "2_lanes_blocks": block_times}
        fastest = fastest_way(ways)
        ratio = {e: paired_ratio(ways[fastest], times[e]) for e in engines}
        batch_ratio = {e: paired_ratio(batch_times, times[e]) for e in engines}
    sc = Scenario.preset("3t3r")
    return {
        "mode": "learning",
        "batch_episodes": batch,
        "steps": steps,
        "threads": THREADS,
        "substeps": sc.substeps,
        "physics_dt_s": sc.physics_dt,
        "control_dt_s": sc.control_dt,
        "episode_steps_per_s": rated,
        "replay": {
            "scenario": "3t3r",
            "control_steps_per_s": raw,
            "thread_scaling": scaling,
            "same_trajectory": bool(same),
            "fastest": fastest,
        },
        "pipeline_thread_scaling": pipeline_scaling,
        "pipeline_to_replay_ratio": ratio,
        "pipeline_to_batch_replay_ratio": batch_ratio,
        "controllers_share": share,
    }


def format_mujoco(m: dict[str, Any]) -> list[str]:
    """The text report's lines for `mujoco_engines`' section."""
    raw, ratio = m["replay"]["control_steps_per_s"], m["pipeline_to_replay_ratio"]
    same = "yes" if m["replay"]["same_trajectory"] else "NO: the ratio is not a fair one"
    lines = [
        f"mujoco, {m['mode']}, batch of {m['batch_episodes']} on {m['threads']} threads, "
        f"{m['substeps']} substeps of {m['physics_dt_s'] * 1000:.0f} ms, episode-steps/s:"
    ]
    lines += [f"  {name}  {_vs(r)}" for name, r in m["episode_steps_per_s"].items()]
    lines.append(
        f"  3t3r replay of the pipeline's own commands, physics only: "
        f"{raw['2_threads']:.0f} control steps/s on one batch of 2 threads,"
    )
    lines.append(
        f"    {raw['2_lanes']:.0f} in lanes stepped from the host, {raw['2_lanes_blocks']:.0f} in "
        f"lanes of blocks (the pipeline's loop), {raw['1_thread']:.0f} on 1 thread "
        f"({m['replay']['thread_scaling']:.2f}x)"
    )
    lines.append(f"    same trajectory as the pipeline: {same}")
    lines.append(
        "  pipeline / replay (the fastest): " + ", ".join(f"{e} {r:.3f}" for e, r in ratio.items())
    )
    lines.append(
        "  pipeline / one-batch replay: "
        + ", ".join(f"{e} {r:.3f}" for e, r in m["pipeline_to_batch_replay_ratio"].items())
    )
    if m["pipeline_thread_scaling"] is not None:
        lines.append(
            f"  the compiled pipeline on 2 threads over 1: {m['pipeline_thread_scaling']:.2f}x"
        )
    if m.get("controllers_share") is not None:
        lines.append(
            f"  the compiled controllers alone (physics that only moves the clocks on): "
            f"{100 * m['controllers_share']:.1f} % of the pipeline's time"
        )
    return lines  # fmt: skip
