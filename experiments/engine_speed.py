"""Speed of the compiled twin (issue 14, in progress): `run_compiled_episodes` against
`run_episodes` with the kinematic backend, on the same episodes.

    python experiments/engine_speed.py [--scenario 3t3r] [--mode learning] [--batch 100]
                                       [--steps 2000] [--repeats 3]

Prints episode-steps/s of both (median of `--repeats` rounds, alternating within each round,
one process), the compiled engine's time split into its kernel launches and the host (the
draws from the episodes' streams, the state and the results), whether every result of the
compiled engine equals the reference's (all fields but `engine`, the learner's report and
values), and the step kernel's first call (one episode, one step) in a fresh process: cold
(an empty kernel cache: Warp generates and compiles the C++) and cached (a second process
loading what the first compiled), each without the imports.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from museum_mj import Scenario
from museum_mj.episode import run_episodes

PROBE = """
import sys, time
from museum_mj import Scenario
from museum_mj.engine.episodes import run_compiled_episodes
sc = Scenario.preset(sys.argv[1])
t0 = time.perf_counter()
run_compiled_episodes(sc, sys.argv[2], "kinematic", [0], 1)
print(time.perf_counter() - t0)
"""


def first_call(cache: str, scenario: str, mode: str) -> float:
    """Seconds of the first `run_compiled_episodes` call in a new process with kernel cache
    `cache`."""
    env = {**os.environ, "WARP_CACHE_PATH": cache}
    out = subprocess.run([sys.executable, "-c", PROBE, scenario, mode], env=env, check=True,
                         capture_output=True, text=True).stdout  # fmt: skip
    return float(out.split()[-1])


def same(got: list, want: list) -> bool:
    """Every result equal: the summary (every JSON field but the engine, and the report) and
    the arrays."""
    return all(
        {**g.summary(), "engine": None} == {**w.summary(), "engine": None}
        and g.arrays.keys() == w.arrays.keys()
        and all(np.array_equal(g.arrays[k], w.arrays[k]) for k in w.arrays)
        for g, w in zip(got, want, strict=True)
    )


def timed(launch: Callable[..., Any], spent: list[float]) -> Callable[..., Any]:
    """`launch` that appends the seconds of each call to `spent`."""

    def run(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return launch(*args, **kwargs)
        finally:
            spent.append(time.perf_counter() - t0)

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="3t3r")
    parser.add_argument("--mode", default="learning")
    parser.add_argument("--batch", type=int, default=100)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        cold = first_call(cache, args.scenario, args.mode)
        cached = first_call(cache, args.scenario, args.mode)
    from museum_mj.engine import episodes

    sc = Scenario.preset(args.scenario)
    seeds = list(range(args.batch))
    episodes.run_compiled_episodes(sc, args.mode, "kinematic", seeds[:1], 1)  # compile or load
    runs = {
        "compiled twin": lambda: episodes.run_compiled_episodes(
            sc, args.mode, "kinematic", seeds, args.steps
        ),
        "run_episodes kinematic": lambda: run_episodes(
            sc, args.mode, "kinematic", seeds, args.steps, engine="reference"
        ),  # fmt: skip
    }
    times: dict[str, list[float]] = {k: [] for k in runs}
    kernel: list[float] = []  # the compiled twin's launches
    results: dict[str, list] = {}
    launch = episodes.wp.launch
    for _ in range(args.repeats):
        for name, run in runs.items():
            episodes.wp.launch = timed(launch, kernel)
            t0 = time.perf_counter()
            try:
                results[name] = run()
            finally:
                episodes.wp.launch = launch
            times[name].append(time.perf_counter() - t0)
    rate = {k: args.batch * args.steps / statistics.median(v) for k, v in times.items()}
    in_kernel = sum(kernel) / sum(times["compiled twin"])
    print(f"{args.scenario} {args.mode}, batch {args.batch}, {args.steps} steps, median of "
          f"{args.repeats}:")  # fmt: skip
    for name, r in rate.items():
        print(f"  {name}: {r / 1e6:.3f} M episode-steps/s ({statistics.median(times[name]):.2f} s)")
    print(f"  compiled twin: {in_kernel:.0%} of its time in the step kernel's launches, "
          f"{1 - in_kernel:.0%} on the host")  # fmt: skip
    print(f"  speed-up: {rate['compiled twin'] / rate['run_episodes kinematic']:.1f}x")
    print(f"  results equal: {same(*results.values())}")
    print(f"  step kernel's first call: cold {cold:.2f} s, cached {cached:.3f} s")


if __name__ == "__main__":
    main()
