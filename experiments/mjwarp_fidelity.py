"""MuJoCo Warp against C MuJoCo in closed loop (issue 17): paired statistics over the same seeds.

    python experiments/mjwarp_fidelity.py [--episodes 100] [--steps 2000]
        [--scenarios 1t2r 3t3r] [--modes apf learning all-adjust]
        [--groups homogeneous heterogeneous]
        [--out experiments/results/mjwarp] [--report-only]

Each configuration (scenario, group, mode) runs the same seeds on the twin (kinematic), C
MuJoCo (mujoco, float64) and MuJoCo Warp (mjwarp, float32, Warp's CPU device here) with the
compiled engine, and appends one JSON line per configuration to OUT/fidelity.jsonl (each
episode's paper metrics per backend, the wall time per backend, the most contacts and
constraint rows any MuJoCo Warp world needed, a divergence if one stopped the batch), so a
long run can stop and its finished configurations still count. OUT/FIDELITY.md is then
written from every line: per paper metric the paired difference mjwarp - mujoco (mean and
95 % interval over seeds, `museum_mj.lab.stats.paired_difference`) beside mujoco - twin and
mjwarp - twin, as the report's physics section has it.

The episodes are shorter than the paper's 20000 steps (MuJoCo Warp on a CPU steps about 250
episode-steps/s at 100 worlds): the report says how long they were.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from museum_mj import metric_table
from museum_mj.atomic import write_atomic
from museum_mj.episode import StepView, run_episodes
from museum_mj.lab import stats
from museum_mj.sim.backends import SimulationDiverged, make_batch
from museum_mj.sim.backends.mjwarp import contact_buffers
from museum_mj.sim.scenario import Scenario

BACKENDS = ("kinematic", "mujoco", "mjwarp")
PAIRS = (("mjwarp", "mujoco"), ("mujoco", "kinematic"), ("mjwarp", "kinematic"))


def run_configuration(sc: Scenario, mode: str, seeds: list[int], steps: int) -> dict[str, Any]:
    """One configuration on the three backends: metrics per backend and seed, wall times,
    MuJoCo Warp's largest contact and constraint-row counts, and a divergence message."""
    line: dict[str, Any] = {"scenario": sc.name, "group": sc.group, "mode": mode,
                            "steps": steps, "seeds": seeds, "metrics": {}, "seconds": {},
                            "diverged": None}  # fmt: skip
    keys = [m.key for m in metric_table.paper_metrics()]
    for backend in BACKENDS:
        sim = backend if backend == "kinematic" else make_batch(sc, backend, seeds)
        most = {"contacts": 0, "rows": 0}

        def watch(view: StepView, sim: Any = sim, most: dict[str, int] = most) -> None:
            d = sim.data
            most["contacts"] = max(most["contacts"], int(d.nacon.numpy()[0]))
            most["rows"] = max(most["rows"], int(d.nefc.numpy().max()))

        start = time.perf_counter()
        try:
            results = run_episodes(sc, mode, sim, seeds, steps,
                                   on_step=watch if backend == "mjwarp" else None)  # fmt: skip
        except SimulationDiverged as err:
            line["diverged"] = f"{backend}: {err}"
            continue
        line["seconds"][backend] = time.perf_counter() - start
        line["metrics"][backend] = {k: [float(r.metrics[k]) for r in results] for k in keys}
        if backend == "mjwarp":
            line["mjwarp_most"] = {
                "contacts_per_world": most["contacts"] / len(seeds),  # the batch's mean
                "rows_per_world": most["rows"],
                "allocated": dict(zip(("contacts", "rows"), contact_buffers(sc.n_robots),
                                      strict=True)),
            }  # fmt: skip
    return line


def _cell(a: list[float], b: list[float], digits: int) -> str:
    d = stats.paired_difference(dict(enumerate(a)), dict(enumerate(b)))
    mark = " *" if d.above(0) or d.below(0) else ""
    return f"{d.estimate:+.{digits}f} [{d.low:+.{digits}f}, {d.high:+.{digits}f}]{mark}"


def report(lines: list[dict[str, Any]]) -> str:
    """FIDELITY.md from the configurations' lines."""
    metrics = metric_table.paper_metrics()
    steps = sorted({ln["steps"] for ln in lines})
    episodes = sorted({len(ln["seeds"]) for ln in lines})
    out = [
        "# MuJoCo Warp against C MuJoCo (closed loop)",
        "",
        f"Written by `experiments/mjwarp_fidelity.py`. Each configuration ran the same "
        f"{'/'.join(map(str, episodes))} seeds on the twin (kinematic), C MuJoCo (mujoco, "
        "float64) and MuJoCo Warp (mjwarp, float32 on Warp's CPU device), compiled engine, "
        f"episodes of {'/'.join(map(str, steps))} control steps (shorter than the paper's "
        "20000: MuJoCo Warp is slow on a CPU). Cells: mean paired difference over seeds "
        "[95 % CI]; * marks an interval that excludes 0.",
        "",
    ]
    for a, b in PAIRS:
        out += [f"## {a} - {b}", "",
                "| scenario | group | mode | seeds | "
                + " | ".join(f"{m.label} [{m.unit}]" if m.unit else m.label for m in metrics)
                + " |", "|" + "---|" * (4 + len(metrics))]  # fmt: skip
        for ln in lines:
            if not {a, b} <= set(ln["metrics"]):
                continue
            cells = [_cell(ln["metrics"][a][m.key], ln["metrics"][b][m.key], m.paired_digits)
                     for m in metrics]  # fmt: skip
            out.append(f"| {ln['scenario']} | {ln['group']} | {ln['mode']} | "
                       f"{len(ln['seeds'])} | " + " | ".join(cells) + " |")  # fmt: skip
        out.append("")
    out += ["## Cost and buffers", "",
            "| scenario | mode | kinematic s | mujoco s | mjwarp s | mjwarp episode-steps/s | "
            "most contacts (batch mean per world) | most rows (one world) | allocated "
            "contacts / rows | diverged |", "|" + "---|" * 10]  # fmt: skip
    for ln in lines:
        s = ln["seconds"]
        most = ln.get("mjwarp_most", {})
        rate = len(ln["seeds"]) * ln["steps"] / s["mjwarp"] if "mjwarp" in s else float("nan")
        alloc = most.get("allocated", {})
        out.append(
            f"| {ln['scenario']} | {ln['mode']} | "
            + " | ".join(f"{s[b]:.1f}" if b in s else "-" for b in BACKENDS)
            + f" | {rate:.0f} | {most.get('contacts_per_world', float('nan')):.1f} | "
            f"{most.get('rows_per_world', '-')} | {alloc.get('contacts', '-')} / "
            f"{alloc.get('rows', '-')} | {ln['diverged'] or 'no'} |"
        )
    out.append("")
    return "\n".join(out)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--scenarios", nargs="+", default=["1t2r", "3t3r"])
    p.add_argument("--modes", nargs="+", default=["apf", "learning", "all-adjust"])
    p.add_argument("--groups", nargs="+", default=["homogeneous", "heterogeneous"])
    p.add_argument("--out", type=Path, default=Path("experiments/results/mjwarp"))
    p.add_argument("--report-only", action="store_true", help="rewrite FIDELITY.md only")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    jsonl = args.out / "fidelity.jsonl"
    if not args.report_only:
        seeds = list(range(args.episodes))
        for name in args.scenarios:
            for group, mode in [(g, m) for g in args.groups for m in args.modes]:
                sc = Scenario.preset(name, group=group)
                line = run_configuration(sc, mode, seeds, args.steps)
                with jsonl.open("a") as f:
                    f.write(json.dumps(line) + "\n")
                    f.flush()
                print(name, group, mode, {k: round(v, 1) for k, v in line["seconds"].items()},
                      line["diverged"], flush=True)  # fmt: skip
    lines = [json.loads(x) for x in jsonl.read_text().splitlines() if x.strip()]
    write_atomic(args.out / "FIDELITY.md", report(lines))
    print(np.round([len(ln["seeds"]) for ln in lines], 0), "configurations reported")


if __name__ == "__main__":
    main()
