"""Could the MuJoCo pipeline hide its controllers behind the physics? (issue 14, target 0.97)

One `mujoco.batch.Batch` serialises its calls, so the compiled engine's act and observe
kernels and the host's checks run while MuJoCo's threads wait. This measures the alternative
the sweep could use without touching the backend: two half batches with one thread each,
each run by the compiled `run_episodes` in its own Python thread (both release the GIL in
their native calls), against one batch on two threads, both over a replay of the one batch's
recorded commands (raw physics, `museum_mj.lab.bench_mujoco.replay`). The halves' rows must
equal the one batch's.

    python experiments/mujoco_halves.py [--steps N] [--repeats K]

Writes experiments/results/mujoco_halves.json (medians of the rounds, s, and the ratios).
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.episode import run_episodes
from museum_mj.lab.bench_machine import machine
from museum_mj.lab.bench_mujoco import Recorder, replay
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.scenario import Scenario

OUT = Path(__file__).parent / "results" / "mujoco_halves.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1024, help="control steps per run")
    parser.add_argument("--repeats", type=int, default=3, help="timed rounds")
    args = parser.parse_args()
    sc, seeds, steps = Scenario.preset("3t3r"), list(range(100)), args.steps
    parts = (seeds[:50], seeds[50:])
    one = MujocoBackend(sc, seeds, 2)
    halves = [MujocoBackend(sc, part, 1) for part in parts]
    raw = MujocoBackend(sc, seeds, 2)
    rec = Recorder(sc, len(seeds), steps)
    first = run_episodes(sc, "learning", one, seeds, steps, engine="compiled", on_step=rec)
    pool = ThreadPoolExecutor(2)

    def both() -> list:
        runs = [pool.submit(run_episodes, sc, "learning", h, part, steps, engine="compiled")
                for h, part in zip(halves, parts, strict=True)]  # fmt: skip
        return [r for run in runs for r in run.result()]

    same = [r.summary() for r in both()] == [r.summary() for r in first]
    times: dict[str, list[float]] = {"one_batch": [], "two_halves": [], "replay": []}
    for _ in range(args.repeats):
        t = time.perf_counter()
        run_episodes(sc, "learning", one, seeds, steps, engine="compiled")
        times["one_batch"].append(time.perf_counter() - t)
        t = time.perf_counter()
        both()
        times["two_halves"].append(time.perf_counter() - t)
        times["replay"].append(replay(raw, rec, steps))
    median = {k: float(np.median(v)) for k, v in times.items()}
    out = {
        "scenario": "3t3r", "mode": "learning", "episodes": len(seeds), "steps": steps,
        "repeats": args.repeats, "machine": machine(), "same_rows": same, "seconds": median,
        "one_batch_to_replay": median["replay"] / median["one_batch"],
        "two_halves_to_replay": median["replay"] / median["two_halves"],
    }  # fmt: skip
    write_atomic(OUT, json.dumps(out, indent=1) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k != "machine"}))


if __name__ == "__main__":
    main()
