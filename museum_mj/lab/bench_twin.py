"""The bench's engine sections (issue 14): both engines side by side, cost against team size,
compile time.

- `side_by_side`: one configuration's run on each engine; the first, untimed run of each
  (also the warm-up) must give the same results on both (`same_results`), else
  `EngineMismatch` (one line, exit 1 through `museum_mj.lab.cli`) and nothing is timed; then
  the runs are timed alternately (compiled, reference; then reference, compiled; ...) in this
  process.
- `twin_engines`: 1t2r and 3t3r learning on the kinematic twin at each batch size asked for
  (the bench: 100 and the sweep's `BATCH_EPISODES`), episode-steps/s of one process: the
  compiled engine on its host threads (one per core) and on one;
- `team_scaling`: the compiled twin with R robots and R targets, R = 2, 4, ... `MAX_ROBOTS`:
  cost per episode-step on one thread and the log-log slope of cost against R (all-pairs
  sensing: near 2).
- `first_call`, `cold_first_call`: the engine kernels' first call, with Warp's kernel cache as
  it is and (in a subprocess pointed at an empty cache, `WARP_CACHE_PATH`) cold.
"""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

from museum_mj.lab.cli import RunFailed
from museum_mj.sim.scenario import MAX_ROBOTS, Scenario
from museum_mj.sim.seeding import BlockNoise

# Warp's kernel-cache entries of museum_mj.engine.step: the act, observe and step kernels live
# there, and it is the only engine module a run compiles (the others hold functions it inlines)
STEP_MODULE = "wp_museum_mj.engine.step_"
SCENARIOS = ("1t2r", "3t3r")
BLOCK = inspect.signature(BlockNoise).parameters["block"].default  # steps per draw, both engines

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

Run = Callable[[], Any]


class EngineMismatch(RunFailed):
    """The engines' results differ on the episodes about to be timed: no speed is reported."""


def run_steps(work: int, batch: int) -> int:
    """Control steps of a timed run of about `work` episode-steps at `batch` episodes: whole
    blocks of `BLOCK` steps once that is a quarter block or more, since both engines draw
    their numbers a whole block at a time (a 20000-step episode draws 39 blocks), so a part
    block would charge them draws they do not use."""
    steps = max(1, work // batch)
    return steps if steps < BLOCK // 4 else BLOCK * max(1, round(steps / BLOCK))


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


def check_equal(results: dict[str, list], what: str) -> None:
    """EngineMismatch naming `what` (the configuration) unless the compiled and reference
    results are equal; nothing to check with one engine."""
    if {"compiled", "reference"} <= results.keys() and not same_results(
        results["compiled"], results["reference"]
    ):
        raise EngineMismatch(
            f"the compiled engine's results differ from the reference's on {what}: "
            "no speed is reported"
        )


def wall_time(run: Run) -> float:
    """Wall time, s, of run()."""
    t0 = time.perf_counter()
    run()
    return time.perf_counter() - t0


def alternate_seconds(
    timed: dict[str, Callable[[], float]], repeats: int,
    after_round: Callable[[int], None] | None = None,
) -> dict[str, list[float]]:  # fmt: skip
    """The seconds each of `timed` returns (it times itself), in each of `repeats` rounds:
    the rounds run the dict's order and its reverse in turn, so that a drift of the machine
    within a round cancels in the rounds' ratios; after_round(i) after round i, if given."""
    times: dict[str, list[float]] = {k: [] for k in timed}
    order = list(timed)
    for i in range(repeats):
        for name in order if i % 2 == 0 else order[::-1]:
            times[name].append(timed[name]())
        if after_round is not None:
            after_round(i)
    return times


def alternate_times(runs: dict[str, Run], repeats: int) -> dict[str, list[float]]:
    """Wall time, s, of each run in each of `repeats` rounds (`alternate_seconds`)."""
    return alternate_seconds({k: partial(wall_time, run) for k, run in runs.items()}, repeats)


# the compiled twin's kernels on one host thread (its draws still on a second), beside its default
ONE_THREAD = "compiled_1_thread"
# The compiled twin's timed runs do this many times the reference's work: a run's set-up and
# results (each episode's streams, start poses, the learner's report: ~50 ms for 100
# episodes on either engine) would be a quarter of a 2048-step run at ~1 M episode-steps/s,
# and are 2-3 % of the sweep's 20000-step episodes, which the rate is for.
LONG_RUN = 10


def side_by_side(
    checks: dict[str, Run], runs: dict[str, Run], repeats: int, what: str
) -> dict[str, list[float]]:
    """`alternate_times` of each engine's run, after `check_equal` on the `checks` (untimed
    runs of the same episodes and steps on each engine; with a `ONE_THREAD` one, also the
    check that it equals the compiled run on its threads)."""
    first = {engine: run() for engine, run in checks.items()}
    check_equal(first, what)
    if ONE_THREAD in first and not same_results(first[ONE_THREAD], first["compiled"]):
        raise EngineMismatch(
            f"the compiled engine's results on one thread differ from those on its threads on "
            f"{what}: no speed is reported"
        )
    return alternate_times(runs, repeats)


def rates(times: dict[str, list[float]], work: int | dict[str, int]) -> dict[str, float]:
    """{engine: `work` (episode-steps per run, or per engine) / median time, episode-steps/s},
    and "ratio" (compiled / reference) when both engines ran: the median of each round's
    ratio, which the machine's drifting load moves less than the ratio of the medians (the
    same in one round)."""
    per = work if isinstance(work, dict) else dict.fromkeys(times, work)
    out = {k: per[k] / float(np.median(v)) for k, v in times.items()}
    if {"compiled", "reference"} <= times.keys():
        scale = per["compiled"] / per["reference"]
        out["ratio"] = scale * paired_ratio(times["reference"], times["compiled"])
    return out


def paired_ratio(numerator_times: Sequence[float], denominator_times: Sequence[float]) -> float:
    """The median over rounds of numerator time / denominator time: the rate of the second
    run over the first's, for the same work, paired within each round."""
    return float(np.median(np.divide(numerator_times, denominator_times)))


def twin_engines(
    engines: Sequence[str], batches: Sequence[int], work: int, repeats: int,
    mode: str = "learning",
) -> dict[str, Any]:  # fmt: skip
    """Both scenarios on the kinematic twin, each engine, each batch size.

    Args:
        engines: from `museum_mj.episode.ENGINES`; batches: episodes per batch;
        work: about the episode-steps per timed run (`run_steps`); repeats: rounds.
    Returns: {"mode", "batches", "episode_steps_per_s": {scenario: {str(batch): {"steps"
        (control steps of each timed run, per engine: the compiled engine's `LONG_RUN`
        times longer), "threads" (the compiled engine's host threads, `kernel_threads`),
        each engine's rate (episode-steps/s of one process), "ratio", and `ONE_THREAD`'s
        rate when the compiled engine runs on more than one}}}}.
    Raises:
        EngineMismatch: the engines' results differ on a configuration.
    """
    from museum_mj.engine.shares import kernel_threads
    from museum_mj.episode import run_episodes

    out: dict[str, dict[str, Any]] = {}
    for name in SCENARIOS:
        sc, out[name] = Scenario.preset(name), {}
        for batch in batches:
            seeds, short = list(range(batch)), run_steps(work, batch)
            steps = {e: run_steps(work * LONG_RUN, batch) if e == "compiled" else short
                     for e in engines}  # fmt: skip
            run = partial(run_episodes, sc, mode, "kinematic", seeds)
            checks = {e: partial(run, short, engine=e) for e in engines}
            runs = {e: partial(run, steps[e], engine=e) for e in engines}
            threads = kernel_threads(batch)
            if "compiled" in runs and threads > 1:
                runs[ONE_THREAD] = partial(runs["compiled"], threads=1)
                checks[ONE_THREAD] = partial(checks["compiled"], threads=1)
                steps[ONE_THREAD] = steps["compiled"]
            what = f"{name} {mode}, kinematic, batch of {batch}"
            times = side_by_side(checks, runs, repeats, what)
            work_of = {k: batch * steps[k] for k in times}
            out[name][str(batch)] = {"steps": steps, "threads": threads,
                                     **rates(times, work_of)}  # fmt: skip
    return {"mode": mode, "batches": list(batches), "episode_steps_per_s": out}


def team_scaling(robots: Sequence[int], batch: int, work: int, repeats: int) -> dict[str, Any]:
    """The compiled twin, learning, R robots and R targets for each R in `robots`, on one
    host thread (the cost of an episode-step, not the process's throughput).

    Returns: {"robots", "batch_episodes", "steps", "episode_steps_per_s" and
        "us_per_episode_step" (one per R, one process), "exponent" (the fitted slope of log
        cost against log R, None for fewer than 2 sizes), "step_exponents" (the slope from
        each size to the next: where the cost bends), "max_robots", "note"}.
    """
    from museum_mj.episode import run_episodes

    seeds, steps = list(range(batch)), run_steps(work, batch)
    runs = {}
    for r in robots:
        sc = Scenario.custom(r, r)
        run_episodes(sc, "learning", "kinematic", seeds, 1, engine="compiled")  # warm-up
        runs[str(r)] = partial(run_episodes, sc, "learning", "kinematic", seeds, steps,
                               engine="compiled", threads=1)  # fmt: skip
    seconds = [float(np.median(t)) for t in alternate_times(runs, repeats).values()]
    us = [1e6 * s / (batch * steps) for s in seconds]
    slope = float(np.polyfit(np.log(robots), np.log(us), 1)[0]) if len(robots) > 1 else None
    local = np.diff(np.log(us)) / np.diff(np.log(robots))
    return {
        "engine": "compiled",
        "mode": "learning",
        "robots": list(robots),
        "batch_episodes": batch,
        "steps": steps,
        "episode_steps_per_s": [1e6 / u for u in us],
        "us_per_episode_step": us,
        "exponent": slope,
        "step_exponents": [float(x) for x in local],
        "max_robots": MAX_ROBOTS,
        "note": f"as many targets as robots, up to the bound of {MAX_ROBOTS} (one 64-bit mask "
        "per robot in the exact minimum cover)",
    }


def first_call(scenario: str = "3t3r", mode: str = "learning") -> dict[str, Any]:
    """The engine kernels' first call in this process (one episode, one step), imports
    excluded.

    Returns {"seconds": wall time of the call, s; "kernel_cache_dir": Warp's cache;
    "kernel_cache_filled": True when the call compiled nothing (no new step-module entry in
    the cache), False when it generated and compiled the kernels}.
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
    empty temporary directory, so Warp compiles the kernels: the cold figure).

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


def compile_times(cold: bool) -> dict[str, Any]:
    """The bench's "compile" section: `first_call` (call it before anything else in the
    process loads the kernels) and, if `cold`, `cold_first_call`'s seconds (~10 s)."""
    first = first_call()
    return {
        "first_call_s": first["seconds"],
        "kernel_cache_dir": first["kernel_cache_dir"],
        "kernel_cache_filled": first["kernel_cache_filled"],
        "cold_first_call_s": cold_first_call()["seconds"] if cold else None,
    }


def _vs(r: dict[str, float]) -> str:
    engines = [e for e in ("compiled", "reference") if e in r]
    threads = r.get("threads", 1)
    named = {"compiled": f"compiled ({threads} threads)" if threads > 1 else "compiled"}
    text = ", ".join(f"{named.get(e, e)} {r[e]:10.0f}" for e in engines)
    text += f" ({r['ratio']:.1f}x)" if "ratio" in r else ""
    return text + (f"; compiled on 1 thread {r[ONE_THREAD]:10.0f}" if ONE_THREAD in r else "")


def format_twin(t: dict[str, Any]) -> list[str]:
    lines = [f"twin (kinematic), {t['mode']}, episode-steps/s of one process:"]
    for name, by_batch in t["episode_steps_per_s"].items():
        lines += [f"  {name}  batch {b:>5}: {_vs(r)}" for b, r in by_batch.items()]
    return lines


def format_compile(c: dict[str, Any]) -> str:
    cached = "cached kernels" if c["kernel_cache_filled"] else "compiled now"
    cold = "" if c["cold_first_call_s"] is None else f", cold {c['cold_first_call_s']:.1f} s"
    return f"compile: engine's first call {c['first_call_s']:.2f} s ({cached}){cold}"


def format_scaling(s: dict[str, Any]) -> list[str]:
    lines = [f"team size: compiled twin, learning, batch of {s['batch_episodes']}, "
             "R robots and R targets:"]  # fmt: skip
    for r, rate, us in zip(s["robots"], s["episode_steps_per_s"], s["us_per_episode_step"],
                           strict=True):  # fmt: skip
        lines.append(f"  R {r:2}: {rate:10.0f} episode-steps/s, {us:7.3f} us per episode-step")
    if s["exponent"] is not None:
        steps = ", ".join(f"{x:.2f}" for x in s["step_exponents"])
        lines.append(f"  cost ~ R^{s['exponent']:.2f} (log-log fit; from one size to the next "
                     f"{steps})")  # fmt: skip
    lines.append(f"  {s['note']}")
    return lines
