"""Where a control step of the compiled MuJoCo pipeline goes (issue 14, target 0.97).

Runs the 3t3r learning pipeline on one `MujocoBackend` of 100 episodes on 2 threads, which
the compiled engine runs in lanes, two per thread (`museum_mj.engine.lanes`: each thread
steps the lane furthest behind, its physics then one launch, with no barrier between the
lanes), timing every
call to a lane's physics and every kernel launch, on the thread that makes it (wall clock,
`time.perf_counter`). Per control step of one thread: its physics, its launches, and the
rest (the host's loop, the draws, the run's set-up and results, spread over its steps).
Then one lane's launch between two physics steps alone (`observe_act_kernel`: step t's
readings, then step t + 1's act) against the two launches it replaced (`observe_kernel`,
`act_kernel`), hot (launched again at once) and right after a physics step of that lane
(MuJoCo's data through the caches first).

    python experiments/mujoco_step_budget.py [--steps N] [--repeats K]

Writes experiments/results/mujoco_step_budget.json (medians over the rounds, microseconds
per control step of one thread's 50 episodes, in two lanes of 25).
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.engine import lanes as engine_lanes
from museum_mj.engine import step as kernel
from museum_mj.engine._warp import wp
from museum_mj.engine.arrays import DEVICE
from museum_mj.engine.episodes import MODES
from museum_mj.engine.shares import packed
from museum_mj.episode import run_episodes
from museum_mj.lab.bench_machine import machine
from museum_mj.sim.backends import mujoco_lanes
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.backends.mujoco_lanes import Lane
from museum_mj.sim.scenario import Scenario

OUT = Path(__file__).parent / "results" / "mujoco_step_budget.json"
EPISODES, THREADS = 100, 2


class Clock:
    """Wall time in the lanes' physics and in their launches (packed, `engine.shares.packed`),
    per thread, and the recorded launch of each kernel of the main thread's lane (to replay
    it alone)."""

    def __init__(self) -> None:
        self.physics: dict[int, float] = defaultdict(float)
        self.kernels: dict[int, float] = defaultdict(float)
        self.last: dict[str, object] = {}
        self.step = Lane.step_physics
        main = threading.get_ident()

        def timed_step(lane: Lane) -> None:
            t = time.perf_counter()
            self.step(lane)
            self.physics[threading.get_ident()] += time.perf_counter() - t

        def timed_packed(launch: object) -> Callable[[], None]:
            run = packed(launch)

            def timed() -> None:
                t = time.perf_counter()
                run()
                self.kernels[threading.get_ident()] += time.perf_counter() - t
                if threading.get_ident() == main:
                    self.last[launch.kernel.key] = launch  # type: ignore[attr-defined]

            return timed

        Lane.step_physics = timed_step  # type: ignore[method-assign]
        engine_lanes.packed = timed_packed  # the lanes' launches, as `run_lanes` packs them

    def reset(self) -> None:
        self.physics.clear()
        self.kernels.clear()

    def per_lane(self, seconds: dict[int, float]) -> float:
        return sum(seconds.values()) / THREADS


def kernels_alone(clock: Clock, lane: Lane, rounds: int = 300) -> dict[str, float]:
    """us of one lane's launch between two physics steps (`observe_act_kernel`) against the
    separate observe and act launches it replaced, each hot and right after that lane's
    physics, alternating round by round (medians)."""
    recorded = clock.last["observe_act_kernel"]
    _, clock_array, tick, e0, c, d, s, link = recorded.fwd_args  # type: ignore[attr-defined]
    fused = packed(recorded)
    tick.numpy()[:] = 1, 1, 1  # step 1 next, and run it: the run's last step acted no more
    act = packed(wp.launch(kernel.act_kernel, dim=lane.n, device=DEVICE, record_cmd=True,
                           inputs=[MODES["learning"], tick, e0, True, c, d, s, link]))  # fmt: skip
    inputs = [True, clock_array, e0, c, s, link]
    observe = packed(wp.launch(kernel.observe_kernel, dim=lane.n, device=DEVICE,
                               record_cmd=True, inputs=inputs))  # fmt: skip
    times: dict[str, list[float]] = defaultdict(list)
    clocks, now = clock_array.numpy(), lane.batch.bind("time")  # the checks' clock: kept true
    for _ in range(rounds):
        for name, launches in (("fused", [fused]), ("separate", [observe, act])):
            clocks[0] = now[0]
            t = time.perf_counter()
            for launch in launches:
                launch()
            times[f"{name}_hot_us"].append(time.perf_counter() - t)
            clock.step(lane)
            clocks[0] = now[0]
            t = time.perf_counter()
            for launch in launches:
                launch()
            times[f"{name}_after_physics_us"].append(time.perf_counter() - t)
    assert not link.flagged.numpy()[0], "a flagged episode skips its act: not a fair timing"
    return {key: 1e6 * float(np.median(v)) for key, v in times.items()}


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
    k = THREADS * mujoco_lanes.LANES_PER_THREAD  # the run's lanes, kept by the backend
    with sim.lanes(k, sim.wheel_speeds, sim._target_positions) as lanes:
        e0 = clock.last["observe_act_kernel"].fwd_args[3]  # type: ignore[attr-defined]
        alone = kernels_alone(clock, next(lane for lane in lanes if lane.first == e0))
    out = {
        "scenario": "3t3r", "mode": "learning", "episodes": EPISODES, "threads": THREADS,
        "lanes": THREADS * mujoco_lanes.LANES_PER_THREAD, "steps": args.steps,
        "repeats": args.repeats, "machine": machine(),
        "per_control_step_of_a_thread": median, "kernels_alone": alone,
    }  # fmt: skip
    write_atomic(OUT, json.dumps(out, indent=1) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k != "machine"}, indent=1))


if __name__ == "__main__":
    main()
