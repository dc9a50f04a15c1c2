"""python -m museum_mj.fidelity: how far real wheel-floor physics is from the ideal twin.

Three measurements, each on the same seeds and wheel commands, of a physical backend
(--backend, default mujoco; any registered backend whose capabilities say `physical`):

1. steady state: constant wheel speeds (straight, spin, arcs) on it; measured forward
   speed and yaw rate against the unicycle's r(wr+wl)/2 and r(wr-wl)/L, and the time to reach
   90 % of the commanded speed from rest (only for a backend with `chassis_velocity` among its
   capabilities; else the report says it was not measured);
2. one-step model error: along closed-loop episodes on it, the kinematic twin is advanced one
   control step from each pose with the same commands, and compared to where the physics put
   the robot (position [mm] and heading [mrad] error per step);
3. open-loop drift: the kinematic twin replays the whole command sequence of an episode from
   the same start, and the distance between the two robots' positions grows with time.

Closed-loop metric differences between the backends come from the sweep (`museum_mj.lab.sweep`).
Writes OUT/fidelity.json, OUT/drift.png and OUT/FIDELITY.md, each under a temporary name first.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from museum_mj.atomic import atomic_path, write_atomic
from museum_mj.control.weighting import MODES
from museum_mj.episode import StepView, run_episodes
from museum_mj.lab.cli import (
    EXIT_STATUS,
    Parser,
    UsageError,
    check_mode,
    check_output_dir,
    cli_main,
    writing,
)
from museum_mj.sim import backend_table
from museum_mj.sim.backends import make_batch
from museum_mj.sim.backends.kinematic import twin_step
from museum_mj.sim.diffdrive import wheels_to_body
from museum_mj.sim.scenario import PRESETS, Scenario

# Every mujoco pose and wheel command of the closed-loop episodes stays in memory, with the
# twin's predictions: a peak of about 0.6 kB per robot and episode-step (measured), so
# 5 x 10^5 episode-steps of 3 robots take 0.9 GB (the default 16 x 3000 of 2 robots: 50 MB).
MAX_EPISODE_STEPS = 500_000

STEADY_CASES = {
    "straight": (8.0, 8.0),
    "spin": (-5.0, 5.0),
    "arc": (4.0, 8.0),
    "tight arc": (1.0, 6.0),
}


def steady_state(
    sc: Scenario, steps: int = 120, settle: int = 40, backend: str | None = None
) -> list[dict[str, Any]]:
    """Measured against ideal speeds for constant wheel commands, robot 0 of a 1-robot museum
    on `backend` (default: `physical_default()`, mujoco), which must have chassis velocities
    (`Capabilities.chassis_velocity`)."""
    backend = backend or physical_default()
    if not backend_table.capabilities(backend).chassis_velocity:
        raise UsageError(f"--backend: {backend!r} has no chassis velocities to measure")
    solo = Scenario.custom(1, 1, physics_dt=sc.physics_dt, control_dt=sc.control_dt)
    spec = solo.robots[0]
    rows = []
    for name, (left, right) in STEADY_CASES.items():
        sim = make_batch(solo, backend, [0])
        sim.reset(robot_poses=np.array([[[-1.2, -1.2, 0.0]]]))
        sim.set_wheel_speeds(np.array([[[left, right]]]))
        v_ideal, w_ideal = map(
            float, wheels_to_body(np.array([left, right]), spec.wheel_radius, spec.axle_length)
        )
        speeds, rise = [], None
        for k in range(steps):
            sim.step()
            vel = sim.chassis_velocity()[0, 0]
            speeds.append(vel)
            if rise is None and abs(v_ideal) > 0 and vel[0] >= 0.9 * v_ideal:
                rise = (k + 1) * sc.control_dt
        v = np.array(speeds[settle:])
        rows.append(
            {
                "case": name,
                "wheels_rad_s": [left, right],
                "speed_ideal_m_s": v_ideal,
                "speed_measured_m_s": float(v[:, 0].mean()),
                "yaw_rate_ideal_rad_s": w_ideal,
                "yaw_rate_measured_rad_s": float(v[:, 2].mean()),
                "lateral_slip_m_s": float(np.abs(v[:, 1]).mean()),
                "rise_time_90_s": rise,
            }
        )
    return rows


def closed_loop(
    sc: Scenario, mode: str, seeds: list[int], steps: int, backend: str | None = None
) -> dict[str, Any]:
    """One-step model error and open-loop drift of the twin along episodes of `mode` on the
    physical `backend` (default: `physical_default()`, mujoco)."""
    backend = backend or physical_default()
    poses, wheels = [], []

    def record(view: StepView) -> None:
        poses.append(view.robot_poses)
        wheels.append(view.wheel_speeds.copy())

    sim = make_batch(sc, backend, seeds)
    start = sim.robot_poses()
    run_episodes(sc, mode, sim, seeds, steps, on_step=record)
    track = np.concatenate([start[None], np.stack(poses)])  # (T+1, E, R, 3)
    commands = np.stack(wheels)  # (T, E, R, 2)
    # one-step error: the twin from every mujoco pose, all steps at once as one big batch
    t, e, r = commands.shape[:3]
    predicted = twin_step(track[:-1].reshape(t * e, r, 3), commands.reshape(t * e, r, 2), sc)
    actual = track[1:].reshape(t * e, r, 3)
    position_error = np.hypot(*(predicted[..., :2] - actual[..., :2]).transpose(2, 0, 1))
    heading_error = np.abs(np.angle(np.exp(1j * (predicted[..., 2] - actual[..., 2]))))
    # open-loop drift: the twin replays the whole command sequence from the same start
    twin = make_batch(sc, backend_table.twin(), seeds)
    twin.reset(robot_poses=start)
    drift = np.empty((t, e, r))
    for k in range(t):
        twin.set_wheel_speeds(commands[k])
        twin.step()
        drift[k] = np.hypot(
            *(twin.robot_poses()[..., :2] - track[k + 1, ..., :2]).transpose(2, 0, 1)
        )
    return {
        "mode": mode,
        "seeds": seeds,
        "steps": steps,
        "one_step_position_error_mm": {
            "median": 1000 * float(np.median(position_error)),
            "p99": 1000 * float(np.percentile(position_error, 99)),
        },
        "one_step_heading_error_mrad": {
            "median": 1000 * float(np.median(heading_error)),
            "p99": 1000 * float(np.percentile(heading_error, 99)),
        },
        "drift_m": drift.reshape(t, -1),
    }


def plot_drift(result: dict[str, Any], sc: Scenario, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    drift = result["drift_m"]
    time = (np.arange(drift.shape[0]) + 1) * sc.control_dt
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.plot(time, np.median(drift, axis=1), label="median robot")
    ax.fill_between(
        time,
        np.percentile(drift, 10, axis=1),
        np.percentile(drift, 90, axis=1),
        alpha=0.3,
        label="10-90 %",
    )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("twin vs physics position [m]")
    ax.set_title(f"Open-loop drift, {result['mode']} commands, {sc.name}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m museum_mj.fidelity",
        description=__doc__.split("\n")[0],
        epilog=EXIT_STATUS,
    )
    p.add_argument("--scenario", choices=sorted(PRESETS), default="1t2r")
    physical = backend_table.physical()
    p.add_argument(
        "--backend",
        choices=sorted(backend_table.physical(opt_in=True)),  # an opt-in one when named
        default=physical[0],
        help="the physical backend measured against the twin",
    )
    p.add_argument(
        "--mode",
        default="learning",
        help=f"weight policy of the closed-loop episodes: one of {', '.join(MODES)}, or "
        "package.module:ClassName",
    )
    p.add_argument("--episodes", type=int, default=16, help="closed-loop episodes (seeds 0..N-1)")
    p.add_argument("--steps", type=int, default=3000, help="control steps of each episode")
    p.add_argument(
        "--out", type=Path, default=Path("experiments/results/fidelity"), help="output directory"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    return cli_main("museum_mj.fidelity", lambda: _main(build_parser().parse_args(argv)))


def _main(args: argparse.Namespace) -> int:
    for name in ("episodes", "steps"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name}: must be a positive integer, got {getattr(args, name)}")
    if args.episodes * args.steps > MAX_EPISODE_STEPS:
        raise UsageError(
            f"--episodes x --steps: at most {MAX_EPISODE_STEPS} episode-steps (every pose and "
            f"command is kept in memory), got {args.episodes * args.steps}"
        )
    sc = Scenario.preset(args.scenario)
    check_mode(args.mode, sc)
    files = {name: args.out / name for name in ("drift.png", "fidelity.json", "FIDELITY.md")}
    check_output_dir(args.out, "--out")
    for path in files.values():
        if path.is_dir():
            raise UsageError(f"--out: {path} is a directory, in the way of an output file")

    measured = backend_table.capabilities(args.backend).chassis_velocity
    steady = steady_state(sc, backend=args.backend) if measured else []
    loop = closed_loop(sc, args.mode, list(range(args.episodes)), args.steps, args.backend)
    drift = loop["drift_m"]
    checkpoints = {
        f"{s:g} s": float(np.median(drift[min(int(s / sc.control_dt), len(drift)) - 1]))
        for s in (1, 10, 30, 60)
        if s / sc.control_dt <= len(drift)
    }
    report = {
        **({} if args.backend == physical_default() else {"backend": args.backend}),
        "scenario": sc.name,
        "physics_dt_s": sc.physics_dt,
        "control_dt_s": sc.control_dt,
        "steady_state": steady,
        "closed_loop": {
            **{k: v for k, v in loop.items() if k != "drift_m"},
            "drift_median_m": checkpoints,
        },
    }
    markdown = format_markdown(report)
    with writing(files["drift.png"]), atomic_path(files["drift.png"]) as tmp:
        plot_drift(loop, sc, tmp)
    with writing(files["fidelity.json"]):
        write_atomic(files["fidelity.json"], json.dumps(report, indent=2))
    with writing(files["FIDELITY.md"]):
        write_atomic(files["FIDELITY.md"], markdown)
    print(markdown)
    return 0


def physical_default() -> str:
    """The backend measured without --backend: the first physical one registered (mujoco)."""
    return backend_table.physical()[0]


def format_markdown(r: dict[str, Any]) -> str:
    """FIDELITY.md of the `fidelity.json` report `r`; a report without "backend" is of the
    default physical backend."""
    backend = r.get("backend", physical_default())
    lines = [
        f"# Physics fidelity: {backend} against the {backend_table.twin()} twin ({r['scenario']})",
        "",
        f"physics_dt {r['physics_dt_s'] * 1000:.0f} ms, control_dt "
        f"{r['control_dt_s'] * 1000:.0f} ms. Generated by `python -m museum_mj.fidelity`.",
        "",
        "## Steady state under constant wheel speeds",
        "",
        "| case | wheels [rad/s] | speed ideal / measured [m/s] | yaw rate ideal / measured "
        "[rad/s] | lateral slip [m/s] | 90 % rise [s] |",
        "|---|---|---|---|---|---|",
    ]
    if not r["steady_state"]:
        lines.append(f"| not measured: {backend} has no chassis velocities | | | | | |")
    for s in r["steady_state"]:
        rise = "-" if s["rise_time_90_s"] is None else f"{s['rise_time_90_s']:.3f}"
        lines.append(
            f"| {s['case']} | {s['wheels_rad_s']} | {s['speed_ideal_m_s']:.4f} / "
            f"{s['speed_measured_m_s']:.4f} | {s['yaw_rate_ideal_rad_s']:.3f} / "
            f"{s['yaw_rate_measured_rad_s']:.3f} | {s['lateral_slip_m_s']:.4f} | {rise} |"
        )
    c = r["closed_loop"]
    lines += [
        "",
        f"## Along closed-loop episodes ({c['mode']}, {len(c['seeds'])} seeds, {c['steps']} steps)",
        "",
        f"- one-step position error: median {c['one_step_position_error_mm']['median']:.2f} mm, "
        f"99th percentile {c['one_step_position_error_mm']['p99']:.2f} mm",
        f"- one-step heading error: median {c['one_step_heading_error_mrad']['median']:.2f} mrad, "
        f"99th percentile {c['one_step_heading_error_mrad']['p99']:.2f} mrad",
        "- open-loop drift (median robot): "
        + ", ".join(f"{k}: {v:.3f} m" for k, v in c["drift_median_m"].items()),
        "",
        "![drift](drift.png)",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
