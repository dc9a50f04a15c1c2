"""Which compiler for the compiled step (issue 14): Numba or NVIDIA Warp, measured on one slice.

The slice is sensing plus the APF vector (targets, robots, walls) for every robot of a batch
of 3t3r episodes: the all-pairs part of the step that the NumPy pipeline spends most of its
ufunc calls on. Each candidate computes the total APF vector (E, R, 2) from poses (E, R, 3)
and target positions (E, M, 2); its result is checked against the NumPy reference
(`museum_mj.sim.sensing.sense` + `museum_mj.control.apf.apf_forces`) before it is timed.

    python experiments/compiler_choice.py [--episodes 100 1000] [--repeats 7] [--out FILE]

Prints and writes (default experiments/results/compiler_choice.json) the cold compile time
(first call, cache emptied), the cached start (a new process loading the cache) and episode-
steps/s of the slice for each candidate and batch size, medians of `--repeats` rounds; the
candidates alternate within each round so a noisy machine affects them alike.
Needs `pip install numba warp-lang` (not dependencies of museum_mj until the choice is made).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from museum_mj import Scenario
from museum_mj.control.apf import apf_forces
from museum_mj.sim.sensing import sense

SC = Scenario.preset("3t3r")
P = SC.apf
# (sensing range, too close, hold, fade, robot full, robot reach, robot gain, wall full,
#  wall reach, wall gain, half size), m and dimensionless
KNOTS = (
    SC.sensing_range, P.target_too_close, P.target_hold, P.target_fade,
    P.robot_repulsion_full, P.robot_repulsion_range, P.robot_repulsion_gain,
    P.wall_repulsion_full, P.wall_repulsion_range, P.wall_repulsion_gain, SC.half_size,
)  # fmt: skip


def reference(poses: np.ndarray, targets: np.ndarray, weights: np.ndarray) -> np.ndarray:
    readings = sense(poses, targets, SC)
    return apf_forces(readings, weights, P, SC.sensing_range).total


def random_state(n_episodes: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """Poses and targets packed densely enough that most robots sense something."""
    rng = np.random.default_rng(seed)
    poses = np.concatenate(
        [rng.uniform(-1.9, 1.9, (n_episodes, 3, 2)), rng.uniform(-3.14, 3.14, (n_episodes, 3, 1))],
        axis=-1,
    )
    poses[: n_episodes // 2, :, :2] *= 0.2  # half the batch crowded near the centre
    targets = rng.uniform(-1.9, 1.9, (n_episodes, 3, 2))
    targets[: n_episodes // 2] *= 0.2
    weights = rng.choice([0.5, 1.0, 1.5], (n_episodes, 3))
    return poses, targets, weights


NUMBA_SOURCE = '''
import math
import numba

@numba.njit(cache=True)
def ramp(d, x0, x1, y0, y1):
    if d <= x0:
        return y0
    if d >= x1:
        return y1
    return y0 + (y1 - y0) * (d - x0) / (x1 - x0)


def slice_(poses, targets, weights, knots, out):
    sr, tc, th, tf, rf, rr, rg, wf, wr, wg, h = knots
    E, R = poses.shape[0], poses.shape[1]
    M = targets.shape[1]
    for e in numba.prange(E):
        for r in range(R):
            x, y, yaw = poses[e, r, 0], poses[e, r, 1], poses[e, r, 2]
            c, s = math.cos(yaw), math.sin(yaw)
            ax = ay = bx = by = wx = wy = 0.0
            for k in range(M + R + 4):
                if k < M:
                    dx, dy = targets[e, k, 0] - x, targets[e, k, 1] - y
                elif k < M + R:
                    if k - M == r:
                        continue
                    dx, dy = poses[e, k - M, 0] - x, poses[e, k - M, 1] - y
                else:
                    w = k - M - R
                    dx = 0.0 if w < 2 else (h if w == 2 else -h) - x
                    dy = 0.0 if w >= 2 else (h if w == 0 else -h) - y
                if math.hypot(dx, dy) > sr:
                    continue
                lx, ly = c * dx + s * dy, c * dy - s * dx
                d = math.hypot(lx, ly)
                if k < M:
                    if d <= tc:
                        mag = ramp(d, 0.0, tc, -1.0, 0.0)
                    elif d <= th:
                        mag = ramp(d, tc, th, 0.0, 1.0)
                    else:
                        mag = ramp(d, tf, sr, 1.0, 0.0) if tf < sr else 1.0
                    mag *= weights[e, r]
                elif k < M + R:
                    mag = -ramp(d, rf, rr, rg, 0.0)
                else:
                    mag = -ramp(d, wf, wr, wg, 0.0)
                f = mag / max(d, 1e-9)
                if k < M:
                    ax += lx * f
                    ay += ly * f
                elif k < M + R:
                    bx += lx * f
                    by += ly * f
                else:
                    wx += lx * f
                    wy += ly * f
            out[e, r, 0] = ax + bx + wx
            out[e, r, 1] = ay + by + wy

parallel_slice = numba.njit(parallel=True, cache=True)(slice_)
serial_slice = numba.njit(slice_)  # uncached: two dispatchers of one function share a cache
'''

WARP_SOURCE = '''
import warp as wp

@wp.func
def ramp(
    d: wp.float64, x0: wp.float64, x1: wp.float64, y0: wp.float64, y1: wp.float64
) -> wp.float64:
    if d <= x0:
        return y0
    if d >= x1:
        return y1
    return y0 + (y1 - y0) * (d - x0) / (x1 - x0)

@wp.kernel
def slice_(
    poses: wp.array3d(dtype=wp.float64),
    targets: wp.array3d(dtype=wp.float64),
    weights: wp.array2d(dtype=wp.float64),
    knots: wp.array(dtype=wp.float64),
    out: wp.array3d(dtype=wp.float64),
):
    i = wp.tid()
    R = poses.shape[1]
    M = targets.shape[1]
    e = i // R
    r = i - e * R
    sr = knots[0]
    tc = knots[1]
    th = knots[2]
    tf = knots[3]
    h = knots[10]
    x = poses[e, r, 0]
    y = poses[e, r, 1]
    c = wp.cos(poses[e, r, 2])
    s = wp.sin(poses[e, r, 2])
    ax = wp.float64(0.0)
    ay = wp.float64(0.0)
    bx = wp.float64(0.0)
    by = wp.float64(0.0)
    wx = wp.float64(0.0)
    wy = wp.float64(0.0)
    for k in range(M + R + 4):
        dx = wp.float64(0.0)
        dy = wp.float64(0.0)
        skip = False
        if k < M:
            dx = targets[e, k, 0] - x
            dy = targets[e, k, 1] - y
        elif k < M + R:
            if k - M == r:
                skip = True
            dx = poses[e, k - M, 0] - x
            dy = poses[e, k - M, 1] - y
        else:
            w = k - M - R
            if w == 0:
                dy = h - y
            elif w == 1:
                dy = -h - y
            elif w == 2:
                dx = h - x
            else:
                dx = -h - x
        if skip or wp.sqrt(dx * dx + dy * dy) > sr:
            continue
        lx = c * dx + s * dy
        ly = c * dy - s * dx
        d = wp.sqrt(lx * lx + ly * ly)
        mag = wp.float64(0.0)
        if k < M:
            if d <= tc:
                mag = ramp(d, wp.float64(0.0), tc, wp.float64(-1.0), wp.float64(0.0))
            elif d <= th:
                mag = ramp(d, tc, th, wp.float64(0.0), wp.float64(1.0))
            elif tf < sr:
                mag = ramp(d, tf, sr, wp.float64(1.0), wp.float64(0.0))
            else:
                mag = wp.float64(1.0)
            mag = mag * weights[e, r]
        elif k < M + R:
            mag = -ramp(d, knots[4], knots[5], knots[6], wp.float64(0.0))
        else:
            mag = -ramp(d, knots[7], knots[8], knots[9], wp.float64(0.0))
        f = mag / wp.max(d, wp.float64(1e-9))
        if k < M:
            ax += lx * f
            ay += ly * f
        elif k < M + R:
            bx += lx * f
            by += ly * f
        else:
            wx += lx * f
            wy += ly * f
    out[e, r, 0] = ax + bx + wx
    out[e, r, 1] = ay + by + wy
'''


def load(source: str, name: str, cache: Path) -> object:
    """Import a kernel module written into the cache folder (Numba caches next to it)."""
    path = cache / f"{name}.py"
    path.write_text(source)
    sys.path.insert(0, str(cache))
    try:
        return __import__(name)
    finally:
        sys.path.remove(str(cache))


# name -> f(poses, targets, weights) -> (read the result, run once): state prepared once
RESIDENT: dict[str, object] = {}


def candidates(cache: Path) -> tuple[dict[str, object], dict[str, float]]:
    """{name: f(poses, targets, weights) -> (E, R, 2)} and each one's first-call time, s."""
    os.environ.setdefault("NUMBA_CACHE_DIR", str(cache / "numba"))
    knots = np.array(KNOTS, dtype=float)
    found: dict[str, object] = {"numpy": reference}
    compile_s: dict[str, float] = {}
    nb = load(NUMBA_SOURCE, "nb_slice", cache)
    for name, fn in (("numba-parallel", nb.parallel_slice), ("numba-serial", nb.serial_slice)):
        def run(poses, targets, weights, fn=fn):  # noqa: ANN001, ANN202
            out = np.empty(poses.shape[:2] + (2,))
            fn(poses, targets, weights, knots, out)
            return out
        found[name] = run
    import warp as wp

    wp.config.kernel_cache_dir = str(cache / "warp")
    wp.config.quiet = True
    wp.init()
    wk = load(WARP_SOURCE, "wp_slice", cache)
    wknots = wp.array(knots, dtype=wp.float64, device="cpu")

    def run_warp(poses, targets, weights):  # noqa: ANN001, ANN202
        args = [wp.array(a, dtype=wp.float64, device="cpu") for a in (poses, targets, weights)]
        out = wp.empty(poses.shape[:2] + (2,), dtype=wp.float64, device="cpu")
        wp.launch(wk.slice_, dim=poses.shape[0] * poses.shape[1],
                  inputs=[*args, wknots, out], device="cpu")  # fmt: skip
        return out.numpy()

    found["warp-cpu"] = run_warp

    def resident(poses, targets, weights):  # noqa: ANN001, ANN202
        """Warp as an engine would use it: the state lives in Warp arrays; only launches."""
        args = [wp.array(a, dtype=wp.float64, device="cpu") for a in (poses, targets, weights)]
        out = wp.empty(poses.shape[:2] + (2,), dtype=wp.float64, device="cpu")
        dim = poses.shape[0] * poses.shape[1]
        # a recorded launch replays with the least Python overhead Warp offers
        cmd = wp.launch(wk.slice_, dim=dim, inputs=[*args, wknots, out], device="cpu",
                        record_cmd=True)  # fmt: skip
        cmd.launch()
        return out.numpy, cmd.launch

    RESIDENT["warp-cpu-resident"] = resident
    state = random_state(8)
    for name, fn in found.items():
        t0 = time.perf_counter()
        fn(*state)
        compile_s[name] = time.perf_counter() - t0
    return found, compile_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, nargs="+", default=[100, 1000])
    parser.add_argument("--repeats", type=int, default=7)
    default_out = Path("experiments/results/compiler_choice.json")
    parser.add_argument("--out", type=Path, default=default_out)
    parser.add_argument("--cache", type=Path, help=argparse.SUPPRESS)  # the cached-start probe
    args = parser.parse_args()
    if args.cache:  # a second process: how long a start takes with the cache filled
        _, compile_s = candidates(args.cache)
        print(json.dumps(compile_s))
        return
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp)
        found, cold = candidates(cache)
        probe = [sys.executable, __file__, "--cache", str(cache)]
        cached = json.loads(subprocess.run(probe, capture_output=True, text=True,
                                           check=True).stdout.splitlines()[-1])  # fmt: skip
        result = {"cold_first_call_s": cold, "cached_first_call_s": cached, "batches": {}}
        for n in args.episodes:
            state = random_state(n, seed=n)
            want = reference(*state)
            runs = {k: (lambda fn=fn, state=state: fn(*state)) for k, fn in found.items()}
            error = {k: float(np.abs(run() - want).max()) for k, run in runs.items()}
            for name, prepare in RESIDENT.items():
                read, runs[name] = prepare(*state)
                error[name] = float(np.abs(read() - want).max())
            calls = max(3, math.ceil(20000 / n))
            times: dict[str, list[float]] = {k: [] for k in runs}
            for _ in range(args.repeats):
                for name, run in runs.items():
                    t0 = time.perf_counter()
                    for _ in range(calls):
                        run()
                    times[name].append((time.perf_counter() - t0) / calls)
            rate = {k: n / statistics.median(v) for k, v in times.items()}
            result["batches"][str(n)] = {"max_abs_error": error, "episode_steps_per_s": rate}
            print(f"batch {n}: " + ", ".join(f"{k} {v / 1e6:.2f} M/s" for k, v in rate.items()))
            print(f"   max |error| against numpy: {error}")
    print("cold first call (s):", {k: round(v, 2) for k, v in cold.items()})
    print("cached first call (s):", {k: round(v, 2) for k, v in cached.items()})
    result["machine"] = {"cpus": os.cpu_count(), "python": sys.version.split()[0]}
    args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
