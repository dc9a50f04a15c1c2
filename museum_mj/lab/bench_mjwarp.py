"""`python -m museum_mj.bench --backend B [--device D]`: one backend's batch scaling (issue 17).

Made for MuJoCo Warp (`--backend mjwarp`), whose speed comes from thousands of worlds
stepped together on a GPU; it measures any registered physical backend the same way:

- batch scaling: the 3t3r learning pipeline (compiled engine) at 64, 256, ... 16384
  episodes, in episode-steps/s (a control step of one episode) and world-steps/s (one
  physics step of one world: `substeps` per control step). A size runs only while its
  predicted time, from the last size's rate, stays under `BUDGET_S` (on a CPU the big sizes
  would take hours): the report says which sizes ran and which did not;
- pipeline / raw: at the smallest size, the pipeline's rate over a replay of its own
  recorded commands with no controller, physics only (`museum_mj.lab.bench_mujoco.replay`),
  the median of `ROUNDS` alternating rounds' ratios (1: the controllers cost nothing);
- host traffic: bytes written to and read from the worlds per control step and the time
  `write_commands` + `robot_poses` + the checks take (`host_bytes` of a backend that has it),
  and a control step through NumPy against one through `step_arrays` (Warp arrays in and
  out, copied by kernels on the device);
- paper grid: the estimated minutes of the paper's grid (2400 episodes x 20000 steps) from
  both scenarios' rates at the sweep's batch (`museum_mj.lab.grid.BATCH_EPISODES`, 100) and
  at the best batch measured (what batching several configurations' seeds would reach);
- the device: the batch's own (`device` of the class, else its capabilities'), and whether
  Warp found a CUDA device (absent: the figures are the CPU's, and the report says so).

The first batch pays the kernels' loading (MuJoCo Warp: about 5 s from Warp's kernel cache,
about a minute per model when it compiles): a warm-up run of each scenario comes first and
its time is reported as "first batch".
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from museum_mj.episode import run_episodes
from museum_mj.lab import grid as grids
from museum_mj.lab.bench_mujoco import Recorder, replay
from museum_mj.lab.bench_twin import paired_ratio
from museum_mj.sim.backends import make_batch
from museum_mj.sim.scenario import Scenario

SCENARIOS = ("3t3r", "1t2r")  # the first also gets pipeline / raw and the host traffic
BATCHES = (64, 256, 1024, 4096, 16384)
BUDGET_S = 120.0  # most predicted seconds of one size's timed run
STEPS = 20  # control steps per timed run (QUICK: 4)
WARM_UP = 3
ROUNDS = 3  # of pipeline / raw


def _cuda() -> str | None:
    """The name of Warp's first CUDA device, None without one."""
    from museum_mj.engine._warp import wp

    return wp.get_cuda_device(0).name if wp.is_cuda_available() else None


def _device(sim: Any, backend: str) -> str:
    return str(getattr(sim, "device", sim.capabilities.device))


def _pipeline(sc: Scenario, backend: str, n: int, steps: int) -> tuple[float, Any]:
    """Seconds of `steps` learning control steps of a fresh batch of n, and the batch."""
    seeds = list(range(n))
    sim = make_batch(sc, backend, seeds)
    run_episodes(sc, "learning", sim, seeds, min(WARM_UP, steps))
    start = time.perf_counter()
    run_episodes(sc, "learning", sim, seeds, steps)
    return time.perf_counter() - start, sim


def host_traffic(sim: Any, steps: int) -> dict[str, Any]:
    """Per control step of `sim`: bytes in and out (`host_bytes`, when the backend has it),
    the seconds of writing the commands, reading the poses and the checks through NumPy
    ("seconds"), and for a backend with `step_arrays` (the commands and poses in Warp arrays,
    copied by kernels) the seconds of a whole control step each way, alternately
    ("step_numpy_s", "step_arrays_s")."""
    sc = sim.scenario
    sim.reset()
    wheels = np.zeros((sim.n_episodes, sc.n_robots, 2))
    targets = sim.target_positions()
    spent = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        sim.write_commands(wheels, targets)
        spent += time.perf_counter() - t0
        sim.step_physics()
        t0 = time.perf_counter()
        sim.robot_poses()
        if hasattr(sim, "status"):
            sim.status()
        spent += time.perf_counter() - t0
    bytes_ = sim.host_bytes() if hasattr(sim, "host_bytes") else None
    out: dict[str, Any] = {"bytes": bytes_, "seconds": spent / steps}
    if hasattr(sim, "step_arrays"):
        from museum_mj.engine._warp import wp

        def array(values: np.ndarray) -> Any:
            return wp.array(values, dtype=wp.float64, device="cpu")  # the engine's device

        w, t = array(wheels), array(targets)
        p = array(np.zeros((sim.n_episodes, sc.n_robots, 3)))
        sim.reset()
        sim.step_arrays(w, t, p)  # the kernels load
        numpy_s = arrays_s = 0.0
        for _ in range(steps):
            t0 = time.perf_counter()
            sim.step_with(wheels, targets)
            sim.robot_poses()
            t1 = time.perf_counter()
            sim.step_arrays(w, t, p)
            numpy_s, arrays_s = numpy_s + t1 - t0, arrays_s + time.perf_counter() - t1
        out |= {"step_numpy_s": numpy_s / steps, "step_arrays_s": arrays_s / steps}
    return out


def run(backend: str, quick: bool = False) -> dict[str, Any]:
    """Every figure of the module docstring for `backend`, as one JSON-ready dict."""
    from museum_mj.lab.bench_machine import machine, paper_grid_minutes

    steps = 4 if quick else STEPS
    batches = BATCHES[:1] if quick else BATCHES
    out: dict[str, Any] = {"backend": backend, "machine": machine(), "cuda": _cuda(),
                           "steps": steps, "budget_s": BUDGET_S, "scenarios": {}}  # fmt: skip
    for name in SCENARIOS:
        sc = Scenario.preset(name)
        t0 = time.perf_counter()
        make_batch(sc, backend, [0]).step()  # the kernels load (or compile) here
        first = time.perf_counter() - t0
        rated: dict[str, float] = {}
        skipped: list[int] = []
        rate = None
        sim = None
        sizes = sorted({grids.BATCH_EPISODES, *batches})
        for n in sizes:
            if rate is not None and n * steps / rate > BUDGET_S:
                skipped.append(n)
                continue
            seconds, sim = _pipeline(sc, backend, n, steps)
            rate = n * steps / seconds
            rated[str(n)] = rate
        device = _device(sim, backend) if sim is not None else "?"
        section: dict[str, Any] = {
            "first_batch_s": first,
            "device": device,
            "substeps": sc.substeps,
            "episode_steps_per_s": rated,
            "world_steps_per_s": {n: r * sc.substeps for n, r in rated.items()},
            "not_run": skipped,
        }
        if name == SCENARIOS[0]:
            n = min(batches)
            seeds = list(range(n))
            sim = make_batch(sc, backend, seeds)
            rec = Recorder(sc, n, steps)
            run_episodes(sc, "learning", sim, seeds, steps, on_step=rec)  # recorded
            piped, raw = [], []
            for _ in range(ROUNDS):  # alternately: the machine's load moves both alike
                t0 = time.perf_counter()
                run_episodes(sc, "learning", sim, seeds, steps)
                piped.append(time.perf_counter() - t0)
                raw.append(replay(sim, rec, steps))
            same = bool(np.array_equal(sim.robot_poses(), rec.poses))
            section["pipeline_to_raw"] = {
                "batch": n, "pipeline_s": piped, "raw_s": raw,
                "ratio": paired_ratio(raw, piped), "same_trajectory": same,
            }  # fmt: skip
            section["host_traffic"] = {"batch": n, **host_traffic(sim, steps)}
        out["scenarios"][name] = section
    out["paper_grid_minutes"] = None
    if {"3t3r", "1t2r"} <= out["scenarios"].keys():
        sweep = str(grids.BATCH_EPISODES)
        r3, r1 = (out["scenarios"][k]["episode_steps_per_s"] for k in ("3t3r", "1t2r"))
        out["paper_grid_minutes"] = {
            f"batch {sweep}": paper_grid_minutes(r3[sweep], r1[sweep]),
            "best batch": paper_grid_minutes(max(r3.values()), max(r1.values())),
        }
    return out


def format_report(r: dict[str, Any]) -> str:
    """The text report of `run`."""
    m = r["machine"]
    gpu = (f"CUDA device: {r['cuda']}" if r["cuda"]
           else "no CUDA device (GPU absent): these are CPU figures")  # fmt: skip
    lines = [f"machine: {m['cpu']}, {m['cores']} cores, mujoco {m['mujoco']}; {gpu}",
             f"{r['backend']}, learning, compiled engine, {r['steps']} control steps per "
             "timed run:"]  # fmt: skip
    for name, s in r["scenarios"].items():
        lines.append(f"  {name} on {s['device']} (first batch {s['first_batch_s']:.1f} s, "
                     f"{s['substeps']} physics steps per control step):")  # fmt: skip
        for n, rate in s["episode_steps_per_s"].items():
            lines.append(f"    {int(n):6d} worlds  {rate:10.0f} episode-steps/s  "
                         f"{s['world_steps_per_s'][n]:10.0f} world-steps/s")  # fmt: skip
        if s["not_run"]:
            lines.append(f"    not run (predicted over {r['budget_s']:.0f} s): "
                         + ", ".join(map(str, s["not_run"])) + " worlds")  # fmt: skip
        if "pipeline_to_raw" in s:
            p, h = s["pipeline_to_raw"], s["host_traffic"]
            same = "yes" if p["same_trajectory"] else "NO"
            lines.append(f"    pipeline / raw physics at {p['batch']} worlds: {p['ratio']:.3f} "
                         f"(same trajectory: {same})")  # fmt: skip
            b = h["bytes"]
            moved = f"{b['in']} B in, {b['out']} B out" if b else "bytes unknown"
            lines.append(f"    host traffic per control step at {h['batch']} worlds: {moved}, "
                         f"{h['seconds'] * 1e6:.0f} us")  # fmt: skip
            if "step_arrays_s" in h:
                lines.append(f"    a control step with NumPy commands and poses "
                             f"{h['step_numpy_s'] * 1e3:.2f} ms, with Warp arrays and kernels "
                             f"(step_arrays) {h['step_arrays_s'] * 1e3:.2f} ms")  # fmt: skip
    g = r["paper_grid_minutes"]
    if g is not None:
        lines.append("paper grid (2400 episodes x 20000 steps), estimated: "
                     + ", ".join(f"{k} {v:.0f} min" for k, v in g.items()))  # fmt: skip
    return "\n".join(lines)
