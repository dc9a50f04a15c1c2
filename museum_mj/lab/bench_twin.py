"""The bench's compiled-twin section (issue 14): `run_compiled_episodes` beside `run_episodes`.

`compiled_twin` checks that the compiled twin's results equal the reference's on the very
episodes it then times, times both alternately (reference, compiled, reference, ...) in this
process, and reports medians and their ratio, the paper-grid estimate from the one-process
rates, and the step kernel's first call in this process, with whether Warp's kernel cache
already held it. A cold first call (an empty kernel cache) is measured only when asked, in a
subprocess pointed at a temporary cache (`WARP_CACHE_PATH`), since it compiles the C++ anew.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from museum_mj.sim.scenario import Scenario

STEP_MODULE = "wp_museum_mj.engine.step_"  # the step kernel's entries in Warp's kernel cache

PROBE = """
import json, os, sys, time
from museum_mj import Scenario
from museum_mj.engine._warp import wp
from museum_mj.engine.episodes import run_compiled_episodes
cache = wp.config.kernel_cache_dir
before = os.listdir(cache)
t0 = time.perf_counter()
run_compiled_episodes(Scenario.preset(sys.argv[1]), sys.argv[2], "kinematic", [0], 1)
print(json.dumps({"seconds": time.perf_counter() - t0, "cache": cache, "entries": before}))
"""


class TwinMismatch(RuntimeError):
    """The compiled twin's results differ from the reference's: its speed is not reported."""


def same_results(got: list, want: list) -> bool:
    """Every EpisodeResult equal but for the engine that made it: the summary (every field
    and the report) and the arrays."""

    def summary(r: Any) -> dict[str, Any]:
        return {k: v for k, v in r.summary().items() if k != "engine"}

    return all(
        summary(g) == summary(w)
        and g.arrays.keys() == w.arrays.keys()
        and all(np.array_equal(g.arrays[k], w.arrays[k]) for k in w.arrays)
        for g, w in zip(got, want, strict=True)
    )


def first_call(scenario: str = "3t3r", mode: str = "learning") -> dict[str, Any]:
    """The step kernel's first call in this process (one episode, one step), imports excluded.

    Returns {"seconds": wall time of the call, s; "kernel_cache_dir": Warp's cache;
    "kernel_cache_filled": True when the call compiled nothing (no new step-kernel entry in
    the cache), False when it generated and compiled the kernel}.
    """
    from museum_mj.engine._warp import wp
    from museum_mj.engine.episodes import run_compiled_episodes

    cache = wp.config.kernel_cache_dir
    before = set(os.listdir(cache)) if os.path.isdir(cache) else set()
    t0 = time.perf_counter()
    run_compiled_episodes(Scenario.preset(scenario), mode, "kinematic", [0], 1)
    seconds = time.perf_counter() - t0
    new = {e for e in os.listdir(cache) if e.startswith(STEP_MODULE)} - before
    return {"seconds": seconds, "kernel_cache_dir": str(cache), "kernel_cache_filled": not new}


def cold_first_call(
    scenario: str = "3t3r", mode: str = "learning", cache: str | None = None
) -> dict[str, Any]:
    """The first call in a new process whose Warp kernel cache is `cache` (default: a new,
    empty temporary directory, so Warp compiles the kernel: the cold figure).

    Returns {"seconds": the call, s, imports excluded; "kernel_cache_dir": the cache the
    subprocess used; "kernel_cache_empty": whether it held nothing before the call}.
    """
    import json

    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "WARP_CACHE_PATH": cache or tmp}
        out = subprocess.run(
            [sys.executable, "-c", PROBE, scenario, mode],
            env=env,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    probe = json.loads(out.strip().splitlines()[-1])
    return {
        "seconds": float(probe["seconds"]),
        "kernel_cache_dir": probe["cache"],
        "kernel_cache_empty": not probe["entries"],
    }


def alternate(runs: dict[str, Callable[[], Any]], repeats: int) -> dict[str, float]:
    """Median wall time, s, of each run, timed in `repeats` rounds in the dict's order."""
    times: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            t0 = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def compiled_twin(
    nsim: int,
    steps: int,
    repeats: int,
    grid_minutes: Callable[[float, float], float],
    cold: bool = False,
    mode: str = "learning",
) -> dict[str, Any]:
    """The compiled twin beside the reference, for 1t2r and 3t3r in `mode`.

    Args:
        nsim: episodes per batch; steps: control steps per timed run; repeats: rounds.
        grid_minutes: the bench's paper-grid estimate, minutes, from the (3t3r, 1t2r) rates.
        cold: also measure the first call with an empty kernel cache (a subprocess, ~10 s).
    Returns: the "compiled_twin" section of the bench's JSON (rates in episode-steps/s of
        one process).
    Raises:
        TwinMismatch: a compiled result differs from the reference's on these episodes.
    """
    from museum_mj.engine.episodes import run_compiled_episodes
    from museum_mj.episode import run_episodes

    first = first_call("3t3r", mode)  # before anything else here loads the step kernel
    seeds = list(range(nsim))
    rates: dict[str, dict[str, float]] = {}
    for name in ("1t2r", "3t3r"):
        sc = Scenario.preset(name)
        runs = {
            "reference": lambda sc=sc: run_episodes(
                sc, mode, "kinematic", seeds, steps, engine="reference"
            ),
            "compiled": lambda sc=sc: run_compiled_episodes(sc, mode, "kinematic", seeds, steps),
        }
        if not same_results(runs["compiled"](), runs["reference"]()):
            raise TwinMismatch(f"compiled twin differs from the reference on {name} {mode}")
        seconds = alternate(runs, repeats)
        rate = {k: nsim * steps / s for k, s in seconds.items()}
        rates[name] = {**rate, "ratio": rate["compiled"] / rate["reference"]}
    return {
        "mode": mode,
        "batch_episodes": nsim,
        "steps": steps,
        "repeats": repeats,
        "results_equal": True,
        "episode_steps_per_s": rates,
        "paper_grid_minutes_one_process": {
            k: grid_minutes(rates["3t3r"][k], rates["1t2r"][k]) for k in ("reference", "compiled")
        },
        "first_call_s": first["seconds"],
        "kernel_cache_dir": first["kernel_cache_dir"],
        "kernel_cache_filled": first["kernel_cache_filled"],
        "cold_first_call_s": cold_first_call("3t3r", mode)["seconds"] if cold else None,
    }


def format_section(t: dict[str, Any]) -> list[str]:
    """The text report's lines for the section `compiled_twin` returned."""
    cached = "cached kernel" if t["kernel_cache_filled"] else "compiled now"
    cold = "" if t["cold_first_call_s"] is None else f", cold {t['cold_first_call_s']:.1f} s"
    grid = t["paper_grid_minutes_one_process"]
    lines = [f"compiled twin (issue 14, not yet the default), {t['mode']}, batch of "
             f"{t['batch_episodes']}, results equal to the reference's"]  # fmt: skip
    for name, r in t["episode_steps_per_s"].items():
        lines.append(f"  {name}  {r['compiled']:10.0f} episode-steps/s in one process, "
                     f"reference {r['reference']:.0f} ({r['ratio']:.1f}x)")  # fmt: skip
    lines.append(f"  paper grid {grid['compiled']:.2f} min in one process, reference "
                 f"{grid['reference']:.1f} min")  # fmt: skip
    lines.append(f"  first call {t['first_call_s']:.2f} s ({cached}){cold}")
    return lines
