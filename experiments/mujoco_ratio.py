"""The compiled MuJoCo pipeline against raw physics, interleaved in one process (issue 14,
target 0.97): the bench's figure with many more rounds, so that the machine's drift between
rounds cancels in each round's ratio.

Per round, on 100 3t3r episodes in learning mode: a replay of the pipeline's own recorded
commands with no controller (`museum_mj.lab.bench_mujoco.replay`) on one batch on MuJoCo's
pool of 2 threads, in lanes stepped from the host (`replay_lanes`) and in lanes of blocks
whose physics compiled code calls (`replay_blocks`, the compiled pipeline's own loop less its
controllers), the compiled pipeline on 2 MuJoCo threads, then the one-thread runs (one
batch, the blocks replay and the pipeline: a sweep worker's case), and "controllers": the
pipeline with no physics, each lane's kernel calling a function that only moves its clock on
(`idle_physics`), so the robots stand and the controllers, the draws and the run's fixed
costs run in full. Per round, pipeline - blocks replay - controllers is what MuJoCo and the
controllers cost each other beside one another (caches), reported as a share of the
pipeline's time ("decomposition"). Ratios are per round,
pipeline rate over replay rate; reported as medians and quartiles over the rounds, by wall
time and by the process's CPU time (both threads). The runs alternate their order from round
to round (A B, B A, ...), so that a drift within a round cancels too. Runs are as long as the
bench's (4096 steps): a run's fixed costs (streams, reset, results, ~0.1 s for 100 episodes)
are under 1 % of it, where they were 3-4 % of a 1024-step run.

    python experiments/mujoco_ratio.py [--steps N] [--rounds K] [--runs NAME ...]

Writes experiments/results/mujoco_ratio.json.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.episode import run_episodes
from museum_mj.lab.bench_machine import machine
from museum_mj.lab.bench_mujoco import (
    Recorder,
    compiled_pipeline,
    fastest_way,
    idle_physics,
    replay,
    replay_blocks,
    replay_lanes,
)
from museum_mj.lab.bench_twin import alternate_seconds
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.scenario import Scenario

OUT = Path(__file__).parent / "results" / "mujoco_ratio.json"
EPISODES = 100


def spread(ratios: np.ndarray) -> dict[str, float]:
    """Median and quartiles of per-round ratios."""
    q1, q2, q3 = np.percentile(ratios, [25, 50, 75])
    return {"median": float(q2), "q1": float(q1), "q3": float(q3)}


# ratio name: (replay, pipeline) runs, pipeline rate over replay rate
RATIOS = {
    "one_batch": ("replay_one_batch", "pipeline"),
    "lanes": ("replay_lanes", "pipeline"),
    "blocks": ("replay_blocks", "pipeline"),
    "1_thread": ("replay_1_thread", "pipeline_1_thread"),
    "blocks_1_thread": ("replay_blocks_1_thread", "pipeline_1_thread"),
}
SCALING = {"replay": ("replay_1_thread", "replay_one_batch"),
           "pipeline": ("pipeline_1_thread", "pipeline")}  # fmt: skip
RUNS = ("replay_one_batch", "replay_lanes", "replay_blocks", "replay_1_thread",
        "replay_blocks_1_thread", "pipeline_1_thread", "controllers")  # fmt: skip


def ratios(t: dict[str, np.ndarray], fastest: str | None) -> dict[str, dict[str, float]]:
    """`spread` of each of `RATIOS` whose runs were timed (seconds per round in t), and
    against the `fastest` 2-thread replay (`fastest_way` of those timed), if any."""
    out = {name: spread(t[replay] / t[pipe]) for name, (replay, pipe) in RATIOS.items()
           if replay in t and pipe in t}  # fmt: skip
    if fastest is not None:
        out["fastest"] = spread(t[fastest] / t["pipeline"])
    return out


def decomposition(t: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Shares of the pipeline's time per round: the controllers alone, and the rest over the
    blocks replay (pipeline - replay - controllers: MuJoCo and the controllers slowing each
    other), when both were timed."""
    if "controllers" not in t or "replay_blocks" not in t:
        return {}
    rest = t["pipeline"] - t["replay_blocks"] - t["controllers"]
    return {"controllers": spread(t["controllers"] / t["pipeline"]),
            "beside_one_another": spread(rest / t["pipeline"])}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4096, help="control steps per run")
    parser.add_argument("--rounds", type=int, default=12, help="alternated rounds")
    parser.add_argument("--runs", nargs="+", choices=RUNS, default=list(RUNS),
                        help="the runs to time (default: all); the pipeline always")  # fmt: skip
    args = parser.parse_args()
    sc, seeds, steps = Scenario.preset("3t3r"), list(range(EPISODES)), args.steps
    one, two = MujocoBackend(sc, seeds, 1), MujocoBackend(sc, seeds, 2)
    rec = Recorder(sc, EPISODES, steps)
    run_episodes(sc, "learning", two, seeds, steps, engine="compiled", on_step=rec)
    pipeline = partial(compiled_pipeline, sc, seeds=seeds, steps=steps)  # of a backend

    runs = {
        "replay_one_batch": partial(replay, two, rec, steps),
        "replay_lanes": partial(replay_lanes, two, rec, steps),
        "replay_blocks": partial(replay_blocks, two, rec, steps),
        "pipeline": pipeline(two),
        "replay_1_thread": partial(replay, one, rec, steps),
        "replay_blocks_1_thread": partial(replay_blocks, one, rec, steps),
        "pipeline_1_thread": pipeline(one),
    }
    if "controllers" in args.runs:
        idle = MujocoBackend(sc, seeds, 2)
        idle_physics(idle, sc, seeds)
        runs["controllers"] = pipeline(idle)
    runs = {k: v for k, v in runs.items() if k in args.runs or k == "pipeline"}
    for run in runs.values():  # warm-up: compiled kernels, MuJoCo's buffers
        run()
    cpu: dict[str, list[float]] = {k: [] for k in runs}
    latest: dict[str, float] = {}  # each run's last wall time, s, for the progress lines

    def timed(key: str) -> Callable[[], float]:
        """Run `key`, keeping its CPU time: its wall time, s."""

        def run() -> float:
            c0 = time.process_time()
            latest[key] = runs[key]()
            cpu[key].append(time.process_time() - c0)
            return latest[key]

        return run

    def report(i: int) -> None:
        done = ", ".join(f"{k} {latest[k]:.2f} s" for k in runs)
        print(f"round {i + 1}/{args.rounds}: {done}", flush=True)

    wall = alternate_seconds({k: timed(k) for k in runs}, args.rounds, report)
    t = {k: np.array(v) for k, v in wall.items()}
    c = {k: np.array(v) for k, v in cpu.items()}
    ways = [k for k in ("replay_one_batch", "replay_lanes", "replay_blocks") if k in t]
    fastest = fastest_way({k: t[k] for k in ways}) if ways else None
    out = {
        "scenario": "3t3r", "mode": "learning", "episodes": EPISODES, "steps": steps,
        "rounds": args.rounds, "machine": machine(),
        "us_per_control_step": {k: 1e6 * float(np.median(v)) / steps for k, v in t.items()},
        "fastest_replay": fastest,
        "pipeline_to_replay": ratios(t, fastest),
        "pipeline_to_replay_cpu_time": ratios(c, fastest),
        "decomposition": decomposition(t),
        "thread_scaling": {
            name: spread(t[slow] / t[fast]) for name, (slow, fast) in SCALING.items()
            if slow in t and fast in t
        },
    }  # fmt: skip
    write_atomic(OUT, json.dumps(out, indent=1) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k != "machine"}, indent=1))


if __name__ == "__main__":
    main()
