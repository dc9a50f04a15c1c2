"""Which batch size the twin's sweep should use: compiled-twin throughput against batch size.

    python experiments/twin_batch.py [--steps 2000] [--repeats 3] [--out FILE]

Times `run_episodes(..., "kinematic", engine="compiled")` of 3t3r learning (the costliest
mode) at batches of 10 ... 800 episodes in one process, each size `repeats` times in
interleaved rounds, and prints the median episode-steps/s per size. The sweep's batch
(`museum_mj.lab.grid.BATCH_EPISODES`) should sit on the plateau; within it, smaller batches
balance the sweep's two workers better and bound memory.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from museum_mj import Scenario
from museum_mj.atomic import write_atomic
from museum_mj.episode import run_episodes

SIZES = (10, 25, 50, 100, 200, 400, 800)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="control steps per run")
    parser.add_argument("--repeats", type=int, default=3, help="rounds over every size")
    parser.add_argument("--out", type=Path, help="also write the figures here, as JSON")
    args = parser.parse_args()
    sc = Scenario.preset("3t3r")
    run_episodes(sc, "learning", "kinematic", [0], 1, engine="compiled")  # load the kernel
    rates: dict[int, list[float]] = {n: [] for n in SIZES}
    for _ in range(args.repeats):
        for n in SIZES:
            t0 = time.perf_counter()
            run_episodes(sc, "learning", "kinematic", list(range(n)), args.steps,
                         engine="compiled")  # fmt: skip
            rates[n].append(n * args.steps / (time.perf_counter() - t0))
    median = {n: float(np.median(v)) for n, v in rates.items()}
    best = max(median.values())
    for n, rate in median.items():
        print(f"batch {n:4d}: {rate / 1e6:.3f} M episode-steps/s ({rate / best:.2f} of the best)")
    if args.out:
        report = {"scenario": "3t3r", "mode": "learning", "steps": args.steps,
                  "repeats": args.repeats, "episode_steps_per_s": median}  # fmt: skip
        write_atomic(args.out, json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    main()
