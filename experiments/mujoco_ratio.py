"""The compiled MuJoCo pipeline against raw physics, interleaved in one process (issue 14,
target 0.97): the bench's figure with many more rounds, so that the machine's drift between
rounds cancels in each round's ratio.

Per round, on 100 3t3r episodes in learning mode: a replay of the pipeline's own recorded
commands with no controller (`museum_mj.lab.bench_mujoco.replay`) on one batch on MuJoCo's
pool of 2 threads, in lanes stepped from the host (`replay_lanes`) and in lanes of blocks
whose physics compiled code calls (`replay_blocks`, the compiled pipeline's own loop less its
controllers), the compiled pipeline on 2 MuJoCo threads, then the one-thread runs (one
batch, the blocks replay and the pipeline: a sweep worker's case). Ratios are per round,
pipeline rate over replay rate; reported as medians and quartiles over the rounds.

    python experiments/mujoco_ratio.py [--steps N] [--rounds K]

Writes experiments/results/mujoco_ratio.json.
"""

from __future__ import annotations

import argparse
import json
from functools import partial
from pathlib import Path

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.episode import run_episodes
from museum_mj.lab.bench_machine import machine
from museum_mj.lab.bench_mujoco import Recorder, replay, replay_blocks, replay_lanes, wall_time
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.scenario import Scenario

OUT = Path(__file__).parent / "results" / "mujoco_ratio.json"
EPISODES = 100


def spread(ratios: np.ndarray) -> dict[str, float]:
    """Median and quartiles of per-round ratios."""
    q1, q2, q3 = np.percentile(ratios, [25, 50, 75])
    return {"median": float(q2), "q1": float(q1), "q3": float(q3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1024, help="control steps per run")
    parser.add_argument("--rounds", type=int, default=12, help="alternated rounds")
    args = parser.parse_args()
    sc, seeds, steps = Scenario.preset("3t3r"), list(range(EPISODES)), args.steps
    one, two = MujocoBackend(sc, seeds, 1), MujocoBackend(sc, seeds, 2)
    rec = Recorder(sc, EPISODES, steps)
    run_episodes(sc, "learning", two, seeds, steps, engine="compiled", on_step=rec)
    runs = {
        "replay_one_batch": partial(replay, two, rec, steps),
        "replay_lanes": partial(replay_lanes, two, rec, steps),
        "replay_blocks": partial(replay_blocks, two, rec, steps),
        "pipeline": partial(wall_time, partial(run_episodes, sc, "learning", two, seeds, steps,
                                            engine="compiled")),
        "replay_1_thread": partial(replay, one, rec, steps),
        "replay_blocks_1_thread": partial(replay_blocks, one, rec, steps),
        "pipeline_1_thread": partial(wall_time, partial(run_episodes, sc, "learning", one, seeds,
                                                     steps, engine="compiled")),
    }  # fmt: skip
    for run in runs.values():  # warm-up: compiled kernels, MuJoCo's buffers
        run()
    times: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(args.rounds):
        for key, run in runs.items():
            times[key].append(run())
    t = {k: np.array(v) for k, v in times.items()}
    out = {
        "scenario": "3t3r", "mode": "learning", "episodes": EPISODES, "steps": steps,
        "rounds": args.rounds, "machine": machine(),
        "us_per_control_step": {k: 1e6 * float(np.median(v)) / steps for k, v in t.items()},
        "pipeline_to_replay": {
            "one_batch": spread(t["replay_one_batch"] / t["pipeline"]),
            "lanes": spread(t["replay_lanes"] / t["pipeline"]),
            "blocks": spread(t["replay_blocks"] / t["pipeline"]),
            "fastest": spread(np.minimum.reduce([t["replay_one_batch"], t["replay_lanes"],
                                                 t["replay_blocks"]]) / t["pipeline"]),
            "1_thread": spread(t["replay_1_thread"] / t["pipeline_1_thread"]),
            "blocks_1_thread": spread(t["replay_blocks_1_thread"] / t["pipeline_1_thread"]),
        },
        "thread_scaling": {
            "replay": spread(t["replay_1_thread"] / t["replay_one_batch"]),
            "pipeline": spread(t["pipeline_1_thread"] / t["pipeline"]),
        },
    }  # fmt: skip
    write_atomic(OUT, json.dumps(out, indent=1) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k != "machine"}, indent=1))


if __name__ == "__main__":
    main()
