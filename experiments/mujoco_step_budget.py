"""Where a control step of the compiled MuJoCo pipeline goes (issue 14, target 0.97).

Runs the 3t3r learning pipeline on one `MujocoBackend` (batch of 100 on 2 threads) on the
compiled engine with 1 and 2 kernel threads, alternately, timing every call to MuJoCo's
physics and every kernel launch of the run (wall clock, `time.perf_counter`): per control
step, physics, the act and observe kernels (with their hand-off to the second thread), and
the rest (the host's loop, draws, copies, the run's set-up and results, spread over its
steps). Then the kernels alone, hot (launched again at once, nothing between) and after a
physics step (MuJoCo's data through the caches first): what the cache costs them.

    python experiments/mujoco_step_budget.py [--steps N] [--repeats K]

Writes experiments/results/mujoco_step_budget.json (medians over the rounds, microseconds
per control step of the 100 episodes).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.engine._warp import wp
from museum_mj.episode import run_episodes
from museum_mj.lab.bench_machine import machine
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.scenario import Scenario

OUT = Path(__file__).parent / "results" / "mujoco_step_budget.json"
EPISODES = 100


class Clock:
    """Wall time spent in MuJoCo's step and in Warp's recorded launches, and the last launch
    of each kernel (to replay it alone)."""

    def __init__(self, sim: MujocoBackend):
        self.physics = self.kernels = 0.0
        self.last: dict[str, object] = {}
        step, launch = sim.step_physics, wp.Launch.launch

        def timed_step() -> None:
            t = time.perf_counter()
            step()
            self.physics += time.perf_counter() - t

        def timed_launch(cmd: object) -> None:
            t = time.perf_counter()
            launch(cmd)
            self.kernels += time.perf_counter() - t
            self.last[cmd.kernel.key] = cmd  # type: ignore[attr-defined]

        sim.step_physics = timed_step  # type: ignore[method-assign]
        wp.Launch.launch = timed_launch  # type: ignore[method-assign]
        self.launch = launch

    def reset(self) -> None:
        self.physics = self.kernels = 0.0


def kernels_alone(clock: Clock, sim: MujocoBackend, rounds: int = 200) -> dict[str, float]:
    """us of the act and observe launches of one thread's run, hot and after physics."""
    act, observe = clock.last["act_kernel"], clock.last["observe_kernel"]
    hot = after = 0.0
    for _ in range(rounds):
        t = time.perf_counter()
        clock.launch(act)
        clock.launch(observe)
        hot += time.perf_counter() - t
        sim.step_physics()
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
    sim = MujocoBackend(sc, seeds, 2)
    clock = Clock(sim)
    run_episodes(sc, "learning", sim, seeds, 20, engine="compiled")  # compiled or loaded
    parts: dict[str, dict[str, list[float]]] = {}
    for _ in range(args.repeats):
        for threads in (1, 2):
            clock.reset()
            t = time.perf_counter()
            run_episodes(sc, "learning", sim, seeds, args.steps, engine="compiled",
                         threads=threads)  # fmt: skip
            total = time.perf_counter() - t
            p = parts.setdefault(f"{threads}_kernel_threads", {})
            us = 1e6 / args.steps
            for key, value in (("step_us", total), ("physics_us", clock.physics),
                               ("kernels_us", clock.kernels),
                               ("rest_us", total - clock.physics - clock.kernels)):  # fmt: skip
                p.setdefault(key, []).append(value * us)
    run_episodes(sc, "learning", sim, seeds, 2, engine="compiled", threads=1)  # one share
    median = {k: {key: float(np.median(v)) for key, v in p.items()} for k, p in parts.items()}
    for p in median.values():
        p["physics_share"] = p["physics_us"] / p["step_us"]
    out = {
        "scenario": "3t3r", "mode": "learning", "episodes": EPISODES, "physics_threads": 2,
        "steps": args.steps, "repeats": args.repeats, "machine": machine(),
        "per_control_step": median, "kernels_alone": kernels_alone(clock, sim),
    }  # fmt: skip
    write_atomic(OUT, json.dumps(out, indent=1) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k != "machine"}, indent=1))


if __name__ == "__main__":
    main()
