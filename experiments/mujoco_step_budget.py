"""Where a control step of the compiled MuJoCo pipeline goes (issue 14, target 0.97).

Runs the 3t3r learning pipeline on one `MujocoBackend` of 100 episodes on 2 threads, which
the compiled engine runs in 2 lanes of 50 (`museum_mj.engine.lanes`: each thread its lane's
act kernel, physics and observe kernel, with no barrier between the lanes), timing every
call to a lane's physics and every kernel launch, on the thread that makes it (wall clock,
`time.perf_counter`). Per control step of one lane: its physics, its two launches, and the
rest (the host's loop, the draws, the run's set-up and results, spread over its steps).
Then one lane's kernels alone, hot (launched again at once, nothing between) and right
after a physics step of that lane (MuJoCo's data through the caches first).

    python experiments/mujoco_step_budget.py [--steps N] [--repeats K]

Writes experiments/results/mujoco_step_budget.json (medians over the rounds, microseconds
per control step of one lane of 50 episodes).
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.engine._warp import wp
from museum_mj.episode import run_episodes
from museum_mj.lab.bench_machine import machine
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.backends.mujoco_lanes import Lane
from museum_mj.sim.scenario import Scenario

OUT = Path(__file__).parent / "results" / "mujoco_step_budget.json"
EPISODES, THREADS = 100, 2


class Clock:
    """Wall time in the lanes' physics and in Warp's recorded launches, per thread, and the
    last launch of each kernel of the main thread's lane (to replay it alone)."""

    def __init__(self) -> None:
        self.physics: dict[int, float] = defaultdict(float)
        self.kernels: dict[int, float] = defaultdict(float)
        self.last: dict[str, object] = {}
        self.step, self.launch = Lane.step_physics, wp.Launch.launch
        main = threading.get_ident()

        def timed_step(lane: Lane) -> None:
            t = time.perf_counter()
            self.step(lane)
            self.physics[threading.get_ident()] += time.perf_counter() - t

        def timed_launch(cmd: object) -> None:
            t = time.perf_counter()
            self.launch(cmd)
            self.kernels[threading.get_ident()] += time.perf_counter() - t
            if threading.get_ident() == main:
                self.last[cmd.kernel.key] = cmd  # type: ignore[attr-defined]

        Lane.step_physics = timed_step  # type: ignore[method-assign]
        wp.Launch.launch = timed_launch  # type: ignore[method-assign]

    def reset(self) -> None:
        self.physics.clear()
        self.kernels.clear()

    def per_lane(self, seconds: dict[int, float]) -> float:
        return sum(seconds.values()) / THREADS


def kernels_alone(clock: Clock, lane: Lane, rounds: int = 200) -> dict[str, float]:
    """us of one lane's act and observe launches, hot and after that lane's physics."""
    act, observe = clock.last["act_kernel"], clock.last["observe_kernel"]
    hot = after = 0.0
    for _ in range(rounds):
        t = time.perf_counter()
        clock.launch(act)
        clock.launch(observe)
        hot += time.perf_counter() - t
        clock.step(lane)
        t = time.perf_counter()
        clock.launch(act)
        clock.launch(observe)
        after += time.perf_counter() - t
    return {"hot_us": 1e6 * hot / rounds, "after_physics_us": 1e6 * after / rounds}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1024, help="control steps per run")
    parser.add_argument("--repeats", type=int, default=5, help="timed rounds")
    args = parser.parse_args()
    sc, seeds = Scenario.preset("3t3r"), list(range(EPISODES))
    sim = MujocoBackend(sc, seeds, THREADS)
    clock = Clock()
    run_episodes(sc, "learning", sim, seeds, 20, engine="compiled")  # compiled or loaded
    parts: dict[str, list[float]] = {}
    for _ in range(args.repeats):
        clock.reset()
        t = time.perf_counter()
        run_episodes(sc, "learning", sim, seeds, args.steps, engine="compiled")
        total = time.perf_counter() - t
        physics, kernels = clock.per_lane(clock.physics), clock.per_lane(clock.kernels)
        us = 1e6 / args.steps
        for key, value in (("step_us", total), ("physics_us", physics),
                           ("kernels_us", kernels),
                           ("rest_us", total - physics - kernels)):  # fmt: skip
            parts.setdefault(key, []).append(value * us)
    median = {key: float(np.median(v)) for key, v in parts.items()}
    median["physics_share"] = median["physics_us"] / median["step_us"]
    with sim.lanes(THREADS, sim.wheel_speeds, sim._target_positions) as lanes:
        alone = kernels_alone(clock, lanes[0])
    out = {
        "scenario": "3t3r", "mode": "learning", "episodes": EPISODES, "lanes": THREADS,
        "episodes_per_lane": EPISODES // THREADS, "steps": args.steps, "repeats": args.repeats,
        "machine": machine(), "per_control_step_of_a_lane": median, "kernels_alone": alone,
    }  # fmt: skip
    write_atomic(OUT, json.dumps(out, indent=1) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k != "machine"}, indent=1))


if __name__ == "__main__":
    main()
