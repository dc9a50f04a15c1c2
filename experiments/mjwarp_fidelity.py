"""MuJoCo Warp against C MuJoCo (issue 17): one step from the same states, and closed loop.

    python experiments/mjwarp_fidelity.py [--episodes 100] [--steps 2000]
        [--scenarios 1t2r 3t3r] [--modes apf learning all-adjust]
        [--groups homogeneous heterogeneous]
        [--out experiments/results/mjwarp] [--per-step-only | --report-only]

Per step (`per_step`, OUT/per_step.json): 16 episodes of each scenario driven by C MuJoCo
under random wheel commands (new ones every 25 control steps, up to full speed, so robots
meet walls and each other); every 10th control step, each world's state (qpos, qvel, ctrl,
mocap, the warm start) is rounded to float32 and stepped once by both, and the robots'
positions, headings, velocities and the normal force of every contact are compared, apart
for states where a chassis touches a wall or another chassis.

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
from museum_mj.sim.backends.mjwarp import contact_buffers, contact_normal_forces
from museum_mj.sim.diffdrive import free_joint_to_pose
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


PER_STEP_EPISODES, PER_STEP_STEPS, EVERY = 16, 400, 10
STATE = ("qpos", "qvel", "ctrl", "qacc_warmstart", "mocap_pos")


def per_step(name: str) -> dict[str, Any]:
    """Errors of one MuJoCo Warp physics step against C MuJoCo's from the same states."""
    import mujoco
    import mujoco_warp as mjw

    from museum_mj.engine._warp import wp
    from museum_mj.sim.backends.mjwarp import MjwarpBackend

    sc = Scenario.preset(name)
    n = PER_STEP_EPISODES
    ref = make_batch(sc, "mujoco", list(range(n)))
    sim = MjwarpBackend(sc, list(range(n)), device="cpu")
    model, ix = ref.model, sim.index
    chassis = set(ix.chassis_geom.tolist())
    rng = np.random.default_rng(7)
    top = sc.robot_values("max_wheel_speed")[None, :, None]
    keys = ("position_m", "heading_rad", "velocity", "normal_force_n")
    kinds = ("floor only", "chassis contact")
    errors: dict[str, dict[str, list[float]]] = {k: {key: [] for key in keys} for k in kinds}
    unmatched = {"floor only": 0, "chassis contact": 0}
    for k in range(PER_STEP_STEPS):
        if k % 25 == 0:
            wheels = rng.uniform(-1, 1, (n, sc.n_robots, 2)) * top
        ref.set_wheel_speeds(wheels)
        ref.step()
        if k % EVERY:
            continue
        datas = [ref.get_data(e) for e in range(n)]
        for key in STATE:
            values = np.stack([getattr(x, key) for x in datas]).astype(np.float32)
            getattr(sim.data, key).assign(values)
            for x, v in zip(datas, values, strict=True):
                getattr(x, key)[:] = v
        for x in datas:
            mujoco.mj_step(model, x)
        with wp.ScopedDevice("cpu"):
            mjw.step(sim.warp_model, sim.data)
        for e, x in enumerate(datas):
            got = sim.get_data(e)
            theirs, mine = contact_normal_forces(model, x), contact_normal_forces(model, got)
            kind = "chassis contact" if any(chassis & set(p) for p in theirs) else "floor only"
            err = errors[kind]
            a, b = (
                got.qpos[ix.root_qpos[:, None] + np.arange(7)],
                x.qpos[ix.root_qpos[:, None] + np.arange(7)],
            )
            err["position_m"].append(float(np.hypot(*(a[:, :2] - b[:, :2]).T).max()))
            yaw = [free_joint_to_pose(q)[:, 2] for q in (a, b)]
            err["heading_rad"].append(float(np.abs(np.angle(np.exp(1j * (yaw[0] - yaw[1])))).max()))
            err["velocity"].append(float(np.abs(got.qvel - x.qvel).max()))
            if mine.keys() != theirs.keys():
                unmatched[kind] += 1
            shared = mine.keys() & theirs.keys()
            err["normal_force_n"].append(
                max((abs(mine[p] - theirs[p]) for p in shared), default=0.0)
            )
    summary: dict[str, Any] = {"scenario": name, "worlds": n, "unmatched_contact_sets": unmatched}
    for kind, err in errors.items():
        summary[kind] = {"states": len(err["position_m"])}
        for key, values in err.items():
            if values:
                quantiles = (("median", 0.5), ("p99", 0.99), ("max", 1.0))
                summary[kind][key] = {q: float(np.quantile(values, p)) for q, p in quantiles}
    return summary


def per_step_report(found: list[dict[str, Any]]) -> list[str]:
    """The per-step section of FIDELITY.md."""
    out = ["## One physics step from the same states", "",
           f"{PER_STEP_EPISODES} episodes per scenario driven by C MuJoCo under random wheel "
           f"commands for {PER_STEP_STEPS} control steps; every {EVERY}th control step each "
           "world's state rounded to float32 and stepped once (16 ms) by both engines. "
           "Largest error over the robots of a state: median / 99th percentile / max over "
           "states. Velocity: any qvel entry (m/s, rad/s; wheels turn up to 10 rad/s).", "",
           "| scenario | states | position [m] | heading [rad] | velocity | normal force [N] "
           "| contact sets differ |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for s in found:
        for kind in ("floor only", "chassis contact"):
            k = s[kind]
            if not k["states"]:
                continue
            keys = ("position_m", "heading_rad", "velocity", "normal_force_n")
            cells = [" / ".join(f"{k[key][q]:.1e}" for q in ("median", "p99", "max"))
                     for key in keys]  # fmt: skip
            out.append(f"| {s['scenario']} ({kind}) | {k['states']} | " + " | ".join(cells)
                       + f" | {s['unmatched_contact_sets'][kind]} |")  # fmt: skip
    return [*out, ""]


def _cell(a: list[float], b: list[float], digits: int) -> str:
    d = stats.paired_difference(dict(enumerate(a)), dict(enumerate(b)))
    mark = " *" if d.above(0) or d.below(0) else ""
    return f"{d.estimate:+.{digits}f} [{d.low:+.{digits}f}, {d.high:+.{digits}f}]{mark}"


def _summary(lines: list[dict[str, Any]]) -> list[str]:
    """One sentence per pair: intervals that exclude 0, and the largest mean difference."""
    out = []
    metrics = metric_table.paper_metrics()
    for a, b in PAIRS:
        found = [
            stats.paired_difference(dict(enumerate(ln["metrics"][a][m.key])),
                                    dict(enumerate(ln["metrics"][b][m.key])))
            for ln in lines if {a, b} <= set(ln["metrics"]) for m in metrics
        ]  # fmt: skip
        excluding = sum(d.above(0) or d.below(0) for d in found)
        largest = {m.label: max((abs(d.estimate) for d in found[i :: len(metrics)]), default=0)
                   for i, m in enumerate(metrics)}  # fmt: skip
        out.append(f"- {a} - {b}: {excluding} of {len(found)} intervals exclude 0; largest "
                   "mean differences " + ", ".join(f"{k} {v:.3g}" for k, v in largest.items())
                   + ".")  # fmt: skip
    return out


def report(lines: list[dict[str, Any]], steps_found: list[dict[str, Any]] | None = None) -> str:
    """FIDELITY.md from the configurations' lines and the per-step comparison."""
    metrics = metric_table.paper_metrics()
    steps = sorted({ln["steps"] for ln in lines})
    episodes = sorted({len(ln["seeds"]) for ln in lines})
    out = [
        "# MuJoCo Warp against C MuJoCo",
        "",
        f"Written by `experiments/mjwarp_fidelity.py`. Each configuration ran the same "
        f"{'/'.join(map(str, episodes))} seeds on the twin (kinematic), C MuJoCo (mujoco, "
        "float64) and MuJoCo Warp (mjwarp, float32 on Warp's CPU device), compiled engine, "
        f"episodes of {'/'.join(map(str, steps))} control steps (shorter than the paper's "
        "20000: MuJoCo Warp is slow on a CPU). Cells: mean paired difference over seeds "
        "[95 % CI]; * marks an interval that excludes 0.",
        "",
        *per_step_report(steps_found or []),
        "## Closed loop",
        "",
        *_summary(lines),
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
            "| scenario | group | mode | kinematic s | mujoco s | mjwarp s | "
            "mjwarp episode-steps/s | most contacts (batch mean per world) | "
            "most rows (one world) | allocated "
            "contacts / rows | diverged |", "|" + "---|" * 11]  # fmt: skip
    for ln in lines:
        s = ln["seconds"]
        most = ln.get("mjwarp_most", {})
        rate = len(ln["seeds"]) * ln["steps"] / s["mjwarp"] if "mjwarp" in s else float("nan")
        alloc = most.get("allocated", {})
        out.append(
            f"| {ln['scenario']} | {ln['group']} | {ln['mode']} | "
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
    p.add_argument("--per-step-only", action="store_true", help="the per-step part only")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    jsonl = args.out / "fidelity.jsonl"
    per_step_json = args.out / "per_step.json"
    if not args.report_only:
        found = [per_step(name) for name in args.scenarios]
        write_atomic(per_step_json, json.dumps(found, indent=2) + "\n")
    if not (args.report_only or args.per_step_only):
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
    found = json.loads(per_step_json.read_text()) if per_step_json.exists() else []
    write_atomic(args.out / "FIDELITY.md", report(lines, found))
    print(np.round([len(ln["seeds"]) for ln in lines], 0), "configurations reported")


if __name__ == "__main__":
    main()
