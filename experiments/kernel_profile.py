"""Where the compiled engine's CPU time goes, by sampling (issue 14): `perf` on the twin's
blocks, on the MuJoCo pipeline in lanes and on the replay of the pipeline's own commands in
the same loop less its controllers (`bench_mujoco.replay_blocks`), every sample attributed
to MuJoCo, a Warp kernel's own function, libm (by function), Python, NumPy or the OS kernel.

Wall-clock splits on a shared machine move with the machine; sample shares are ratios within
one run. Warp compiles its CPU kernels in memory, so `perf` sees their samples as bare
addresses. Here the engine's modules are compiled once more with line tables
(`cpu_compiler_flags` plus `-debug-info-kind=line-tables-only`, which changes no
instruction and has its own cache entry, ~20 s the first time); each workload prints where
its kernels were loaded, and `addr2line` names the Warp function of every sample, with the
functions inlined into it (self: the innermost of the engine's functions; inclusive: every
function on the inline chain).

The pipeline and the replay step the same physics (the same trajectory, so the same MuJoCo
work per episode-step), so the controllers' own samples are the pipeline's less the replay's,
the replay scaled to the pipeline's MuJoCo samples: per component c, `controllers` holds
pipeline[c] - replay[c] * pipeline[MuJoCo] / replay[MuJoCo], as shares of the pipeline's
samples (with libm by function), their sum, the pipeline / replay ratio in CPU time it
implies (1 - that sum), and in microseconds per episode-step what the 0.97 target allows
the controllers (3 % of the pipeline's CPU) against what they take.

    python experiments/kernel_profile.py [--seconds S] [--workloads twin mujoco replay]
        [--physics-dt S] [--out FILE]

A run of some workloads keeps the others' figures in the results file (those of the same
physics_dt). `--physics-dt` sets MuJoCo's timestep (s; the scenario's 0.016 by default, two
physics steps per 32 ms control step): the controllers' work is per control step, MuJoCo's
per physics step, so their share shrinks as the physics steps shorten.

Needs `perf` (Debian's linux-perf) and `addr2line` (binutils), and permission to record
(root, or kernel.perf_event_paranoid <= 1). Writes experiments/results/kernel_profile.json:
per workload the share of the samples by component and their CPU time in microseconds per
episode-step (samples / `FREQUENCY` over the episode-steps run while sampling), libm's
samples by function, and the kernels' samples by Warp function; and `controllers` (above)
from a run that profiled both the mujoco and the replay workloads (a run of only one of
them drops it).
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

OUT = Path(__file__).parent / "results" / "kernel_profile.json"
LINE_TABLES = " -debug-info-kind=line-tables-only -dwarf-version=4"
EPISODES = 100
FREQUENCY = 2000  # samples per CPU-second of each thread
TARGET = 0.97  # issue 14: pipeline / raw physics
WORKLOADS = {
    "twin": "the twin's blocks in lanes, 2 threads",
    "mujoco": "the MuJoCo pipeline in lanes, 2 MuJoCo threads",
    "replay": "the pipeline's recorded commands replayed in its own loop less its "
              "controllers (lanes of blocks, 2 MuJoCo threads)",
}  # fmt: skip
COMPONENTS = (  # (name, substring of perf's dso), first match wins
    ("MuJoCo", "libmujoco"),
    ("MuJoCo", "site-packages/mujoco/"),  # its Python bindings' native modules
    ("clock_gettime (vdso)", "vdso"),
    ("libm", "libm.so"),
    ("Python", "libpython"),
    ("NumPy", "numpy"),
    ("OS kernel", "kernel.kallsyms"),
    ("C library", "libc.so"),
    ("Warp runtime", "warp"),
)


def child(workload: str, seconds: float, physics_dt: float) -> None:
    """The workload, warmed up (compiled), then run on a signal for `seconds`; prints the
    load address of each engine module's kernels as JSON."""
    import warp

    warp.config.cpu_compiler_flags = (warp.config.cpu_compiler_flags or "") + LINE_TABLES
    from museum_mj.episode import run_episodes
    from museum_mj.sim.scenario import Scenario

    sc, seeds = Scenario.preset("3t3r", physics_dt=physics_dt), list(range(EPISODES))
    from museum_mj.engine import lanes as engine_lanes
    from museum_mj.engine import shares
    from museum_mj.lab.bench_mujoco import Recorder, replay_blocks

    launches: dict[str, object] = {}  # one launch of each kernel, to read its address
    original, pack = warp.Launch.launch, engine_lanes.packed

    def spy(self: object) -> None:  # the twin's block launches
        launches.setdefault(self.kernel.key, self)  # type: ignore[attr-defined]
        original(self)

    def spy_packed(launch: object) -> object:  # the MuJoCo lanes' packed launches
        launches.setdefault(launch.kernel.key, launch)  # type: ignore[attr-defined]
        return pack(launch)

    warp.Launch.launch = spy  # type: ignore[method-assign]
    engine_lanes.packed = spy_packed
    shares.packed = spy_packed  # the replay's launches (`replay_blocks` imports it per call)
    steps = 4096
    if workload == "twin":
        backend: object = "kinematic"
        threads = 2
    else:
        from museum_mj.sim.backends.mujoco import MujocoBackend

        backend = MujocoBackend(sc, seeds, 2)
        threads = None
    if workload == "replay":
        rec = Recorder(sc, EPISODES, steps)
        run_episodes(sc, "learning", backend, seeds, steps, engine="compiled", on_step=rec)
        replay_blocks(backend, rec, steps)

        def run() -> None:
            replay_blocks(backend, rec, steps)
    else:
        run_episodes(sc, "learning", backend, seeds, 600, engine="compiled", threads=threads)

        def run() -> None:
            run_episodes(sc, "learning", backend, seeds, steps, engine="compiled",
                         threads=threads)  # fmt: skip

    print("READY", flush=True)
    sys.stdin.readline()
    runs, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        run()
        runs += 1
    wall = time.perf_counter() - t0
    where = []
    for key, launch in launches.items():
        forward = launch.hooks.forward  # type: ignore[attr-defined]
        module = launch.module_exec  # type: ignore[attr-defined]
        where.append({"kernel": key, "address": ctypes.cast(forward, ctypes.c_void_p).value,
                      "module": module.module_hash.hex()[:7]})  # fmt: skip
    print("WHERE " + json.dumps({"kernels": where, "episode_steps": runs * steps * EPISODES,
                                 "wall_s": wall}), flush=True)  # fmt: skip


def record(workload: str, seconds: float, physics_dt: float, data: str) -> dict:
    """Runs `child` under `perf record` (from its signal on), returns what it printed."""
    proc = subprocess.Popen([sys.executable, __file__, "--child", workload, "--seconds",
                             str(seconds), "--physics-dt", repr(physics_dt)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert proc.stdout is not None and proc.stdin is not None
    for line in proc.stdout:
        if line.startswith("READY"):
            break
    else:  # the workload ended before it was ready
        proc.wait()
        raise SystemExit(f"kernel_profile: the {workload} workload failed to start")
    perf = subprocess.Popen(["perf", "record", "-F", str(FREQUENCY), "-p", str(proc.pid), "-o",
                             data],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    time.sleep(1.0)  # perf attached
    proc.stdin.write("go\n")
    proc.stdin.flush()
    found = None
    for line in proc.stdout:
        if line.startswith("WHERE "):
            found = json.loads(line[len("WHERE ") :])
    proc.wait()
    perf.wait()
    if found is None or proc.returncode != 0:
        raise SystemExit(f"kernel_profile: the {workload} workload failed")
    return found


def object_file(module: str, kernel: str) -> tuple[str, int]:
    """The cached object file of a Warp module (by its hash's first 7 digits) and the
    offset of `kernel`'s forward entry in it."""
    from museum_mj.warp_init import wp

    files = glob.glob(f"{wp.config.kernel_cache_dir}/wp_*_{module}/*.o")
    if not files:
        raise SystemExit(f"kernel_profile: no cached object file for module {module}")
    names = subprocess.run(["nm", files[0]], capture_output=True, text=True, check=True)
    for line in names.stdout.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2].startswith(kernel) and parts[2].endswith("_cpu_forward"):
            return files[0], int(parts[0], 16)
    raise SystemExit(f"kernel_profile: {kernel} not in {files[0]}")


def attribute(data: str, found: dict) -> dict:
    """Shares of the samples by component, and of the kernels' samples by Warp function."""
    script = subprocess.run(["perf", "script", "-i", data, "-F", "ip,sym,dso"],
                            capture_output=True, text=True, check=True).stdout  # fmt: skip
    bases = []  # (load address of the module's .text, object file)
    for k in found["kernels"]:
        obj, offset = object_file(k["module"], k["kernel"])
        bases.append((k["address"] - offset, obj))
    parts: collections.Counter[str] = collections.Counter()
    libm: collections.Counter[str] = collections.Counter()
    jit: dict[str, collections.Counter[int]] = collections.defaultdict(collections.Counter)
    for line in script.splitlines():
        fields = line.split(None, 1)
        if len(fields) != 2 or "(" not in fields[1]:
            continue
        ip = int(fields[0], 16)
        sym, _, dso = fields[1].rpartition("(")
        if "libm.so" in dso:
            libm[sym.strip()] += 1
        if "perf-" in dso or "unknown" in dso:  # code with no file: Warp's kernels
            base, obj = max(((b, o) for b, o in bases if b <= ip), default=(0, ""))
            if obj:
                parts["Warp kernels"] += 1
                jit[obj][ip - base] += 1
                continue
        parts[next((name for name, key in COMPONENTS if key in dso), "other")] += 1
    total = sum(parts.values())
    own: collections.Counter[str] = collections.Counter()
    within: collections.Counter[str] = collections.Counter()
    for obj, offsets in jit.items():
        for chain, n in zip(_chains(obj, sorted(offsets)), (offsets[o] for o in sorted(offsets)),
                            strict=True):  # fmt: skip
            user = [f for f, loc in chain if ".cpp:" in loc and "_cpu_kernel_forward" not in f]
            own[user[0] if user else "the kernel's own body"] += n
            for f in set(user):
                within[f] += n
    kernels = parts["Warp kernels"] or 1
    us = 1e6 / FREQUENCY / found["episode_steps"]  # CPU us per episode-step of one sample
    return {
        "samples": total,
        "by_component": {k: round(v / total, 4) for k, v in parts.most_common()},
        "cpu_us_per_episode_step": {k: round(v * us, 3) for k, v in parts.most_common()},
        "libm_by_function": {k: round(v / total, 4) for k, v in libm.most_common(8)},
        "kernels_by_function_self": {k: round(v / kernels, 4) for k, v in own.most_common(25)},
        "kernels_by_function_inclusive": {
            k: round(v / kernels, 4) for k, v in within.most_common(25)
        },  # fmt: skip
    }


def _chains(obj: str, offsets: list[int]) -> list[list[tuple[str, str]]]:
    """Per offset in `obj`, the inline chain (function, file:line), innermost first."""
    out = subprocess.run(["addr2line", "-a", "-i", "-f", "-C", "-e", obj,
                          *[hex(o) for o in offsets]], capture_output=True, text=True,
                         check=True).stdout.splitlines()  # fmt: skip
    chains: list[list[tuple[str, str]]] = []
    i = 0
    while i < len(out):
        if out[i].startswith("0x"):
            chains.append([])
            i += 1
            continue
        name = out[i].split("(")[0].removeprefix("void ").removesuffix("_0")
        chains[-1].append((name, out[i + 1]))
        i += 2
    return chains


def controllers(pipeline: dict, replay: dict) -> dict:
    """The pipeline's samples less the replay's, scaled to the same MuJoCo work (module
    docstring): shares of the pipeline's samples by component and libm function, their sum,
    the CPU-time ratio pipeline / replay it implies, and the 0.97 target's budget."""
    scale = pipeline["by_component"]["MuJoCo"] / replay["by_component"]["MuJoCo"]

    def less(ours: dict, theirs: dict) -> dict:
        keys = list(dict.fromkeys([*ours, *theirs]))
        return {k: round(ours.get(k, 0.0) - theirs.get(k, 0.0) * scale, 4) for k in keys}

    by_component = less(pipeline["by_component"], replay["by_component"])
    by_component.pop("MuJoCo")
    share = sum(by_component.values())
    total_us = sum(pipeline["cpu_us_per_episode_step"].values())
    return {
        "by_component": by_component,
        "libm_by_function": less(pipeline["libm_by_function"], replay["libm_by_function"]),
        "share": round(share, 4),
        "pipeline_to_replay_cpu_ratio": round(1.0 - share, 4),
        "cpu_us_per_episode_step": round(share * total_us, 3),
        "target": TARGET,
        "budget_us_per_episode_step": round((1.0 - TARGET) * total_us, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="sampled wall time, s")
    parser.add_argument("--workloads", nargs="+", default=list(WORKLOADS), choices=WORKLOADS)
    parser.add_argument("--physics-dt", type=float, default=None,
                        help="MuJoCo's timestep, s (default: the scenario's)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=OUT, help="results file (JSON)")
    parser.add_argument("--child", choices=WORKLOADS, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.seconds, args.physics_dt)
        return
    for tool in ("perf", "addr2line", "nm"):
        if shutil.which(tool) is None:
            parser.exit(2, f"kernel_profile: needs {tool} (Debian: linux-perf, binutils)\n")
    from museum_mj.atomic import write_atomic
    from museum_mj.lab.bench_machine import machine
    from museum_mj.sim.errors import ConfigError
    from museum_mj.sim.scenario import Scenario

    default = Scenario.preset("3t3r").physics_dt
    physics_dt = default if args.physics_dt is None else args.physics_dt
    try:
        Scenario.preset("3t3r", physics_dt=physics_dt)
    except ConfigError as err:
        parser.exit(2, f"kernel_profile: --physics-dt: {err}\n")
    result: dict = {"episodes": EPISODES, "scenario": "3t3r", "mode": "learning",
                    "physics_dt": physics_dt, "seconds": args.seconds,
                    "machine": machine()}  # fmt: skip
    kept = json.loads(args.out.read_text()) if args.out.exists() else {}
    if kept.get("physics_dt", default) != physics_dt:
        kept = {}  # another timestep's figures: none kept
    result.update({w: kept[w] for w in WORKLOADS if w in kept})  # the workloads not rerun
    with tempfile.TemporaryDirectory() as tmp:
        for workload in args.workloads:
            data = os.path.join(tmp, f"{workload}.data")
            found = record(workload, args.seconds, physics_dt, data)
            result[workload] = {
                "what": WORKLOADS[workload],
                "episode_steps_per_s": found["episode_steps"] / found["wall_s"],
                **attribute(data, found),
            }  # fmt: skip
            print(json.dumps({workload: result[workload]}, indent=1), flush=True)
    pair = {"mujoco", "replay"} & set(args.workloads)
    if len(pair) == 2:  # from this run's two profiles only, never one of them and a kept one
        result["controllers"] = controllers(result["mujoco"], result["replay"])
        print(json.dumps({"controllers": result["controllers"]}, indent=1), flush=True)
    elif not pair and "controllers" in kept:
        result["controllers"] = kept["controllers"]
    write_atomic(args.out, json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
