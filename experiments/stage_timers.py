"""What MuJoCo's stage timers cost a museum batch: the same physics steps with the `mujoco`
package's clock as `mjcb_time` (on) and with none (off, as `MujocoBackend` runs), in
alternated rounds in one process (A B, B A, ...), timed by the thread's CPU time; and whether
the state is the same bit for bit either way.

    python experiments/stage_timers.py [--rounds K] [--steps N]

3t3r, 50 episodes on one MuJoCo thread, every wheel at 4 rad/s. Writes
experiments/results/stage_timers.json: per round the CPU seconds of each setting, the median
and quartiles of off / on, and `same_state`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.lab.bench_machine import machine
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.backends.mujoco_cbatch import stage_timers
from museum_mj.sim.scenario import Scenario

OUT = Path(__file__).parent / "results" / "stage_timers.json"
EPISODES = 50


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=30, help="alternated rounds")
    parser.add_argument("--steps", type=int, default=400, help="physics steps per run")
    args = parser.parse_args()
    if args.rounds < 1 or args.steps < 1:
        parser.error("--rounds and --steps must be at least 1")
    sim = MujocoBackend(Scenario.preset("3t3r"), list(range(EPISODES)), 1)
    sim.set_wheel_speeds(np.full((EPISODES, 3, 2), 4.0))
    batch = sim._batch
    batch.step(nstep=50)  # under way
    start = batch.state.copy()
    ends: dict[bool, np.ndarray] = {}

    def run(on: bool) -> float:
        """CPU seconds of `steps` physics steps from `start` with the timers on or off."""
        stage_timers(on)
        batch.state[:] = start
        t = time.thread_time()
        batch.step(nstep=args.steps)
        seconds = time.thread_time() - t
        ends[on] = batch.state.copy()
        return seconds

    seconds: dict[bool, list[float]] = {True: [], False: []}
    try:
        run(True)  # warm-up
        run(False)
        for i in range(args.rounds):
            for on in (True, False) if i % 2 == 0 else (False, True):
                seconds[on].append(run(on))
    finally:
        stage_timers(False)
    ratio = np.array(seconds[False]) / np.array(seconds[True])
    q1, q2, q3 = np.percentile(ratio, [25, 50, 75])
    result = {
        "machine": machine(), "episodes": EPISODES, "physics_steps": args.steps,
        "rounds": args.rounds, "cpu_s": {"on": seconds[True], "off": seconds[False]},
        "off_over_on": {"median": float(q2), "q1": float(q1), "q3": float(q3)},
        "same_state": bool(np.array_equal(ends[True], ends[False])),
    }  # fmt: skip
    write_atomic(OUT, json.dumps(result, indent=1) + "\n")
    print(f"off / on CPU time: {q2:.3f} (quartiles {q1:.3f}-{q3:.3f}), "
          f"same state: {result['same_state']}")  # fmt: skip


if __name__ == "__main__":
    main()
