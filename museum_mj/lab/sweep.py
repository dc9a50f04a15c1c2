"""python -m museum_mj.sweep: grids of episodes, stored append-only, resumable.

    python -m museum_mj.sweep --grid paper --backend kinematic       # 12 configs x 100 x 20000
    python -m museum_mj.sweep --grid paper --backend mujoco --episodes 20
    python -m museum_mj.sweep --grid smoke                           # seconds, both backends

A configuration is (scenario, group, mode, backend); its episodes (seeds 0..N-1) run as one
batch: on mujoco one `mujoco.batch.Batch` on every core (GIL released), on kinematic one
process per core over the configurations. Each episode's summary
is appended to OUT/results.jsonl as soon as its batch ends; a rerun skips the (configuration,
seed) pairs already there. `museum_mj.lab.report` turns the rows into tables, figures and REPORT.md.
"""

from __future__ import annotations

import argparse
import itertools
import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from museum_mj.control.weighting import MODES
from museum_mj.lab.store import append_jsonl, read_jsonl
from museum_mj.sim.backends import BACKENDS
from museum_mj.sim.scenario import GROUPS, ConfigError, Scenario

GRIDS = {
    "paper": {"scenarios": ("1t2r", "3t3r"), "episodes": 100, "steps": 20000},
    "smoke": {"scenarios": ("1t2r",), "episodes": 2, "steps": 300},
}


@dataclass(frozen=True)
class Config:
    scenario: str
    group: str
    mode: str
    backend: str

    def key(self) -> tuple[str, str, str, str]:
        return (self.scenario, self.group, self.mode, self.backend)


def grid_configs(
    scenarios: tuple[str, ...], backends: tuple[str, ...], modes: tuple[str, ...] = MODES
) -> list[Config]:
    return [
        Config(s, g, m, b) for b, s, g, m in itertools.product(backends, scenarios, GROUPS, modes)
    ]


def run_config(
    config: Config, seeds: list[int], steps: int, config_file: Path | None
) -> list[dict[str, Any]]:
    """Run one configuration's episodes as a batch; returns their summaries."""
    from museum_mj.episode import run_episodes

    sc = (
        Scenario.from_toml(config_file, config.scenario, config.group)
        if config_file
        else Scenario.preset(config.scenario, config.group)
    )
    results = run_episodes(sc, config.mode, config.backend, seeds, steps)
    return [r.summary() for r in results]


def done_keys(path: Path) -> set[tuple[Any, ...]]:
    return {
        (r["scenario"], r["group"], r["mode"], r["backend"], r["seed"], r["steps"])
        for r in read_jsonl(path)
    }


def run_sweep(
    configs: list[Config],
    episodes: int,
    steps: int,
    out: Path,
    config_file: Path | None = None,
    workers: int | None = None,
) -> int:
    """Run every configuration's missing episodes; returns the number of episodes run."""
    from museum_mj.lab.progress import progress_bar

    store = out / "results.jsonl"
    done = done_keys(store)
    todo = []
    for c in configs:
        seeds = [s for s in range(episodes) if (*c.key(), s, steps) not in done]
        if seeds:
            todo.append((c, seeds))
    total = sum(len(s) for _, s in todo)
    workers = workers or min(2, os.cpu_count() or 1)
    physics = [t for t in todo if t[0].backend == "mujoco"]
    twin = [t for t in todo if t[0].backend != "mujoco"]
    with progress_bar(total, "episodes") as bar:
        for config, seeds in physics:  # Batch threads already use every core
            for row in run_config(config, seeds, steps, config_file):
                append_jsonl(store, row)
            bar.update(len(seeds))
        if twin:
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(workers, mp_context=context) as pool:
                futures = {pool.submit(run_config, c, s, steps, config_file): s for c, s in twin}
                for future in as_completed(futures):
                    for row in future.result():
                        append_jsonl(store, row)
                    bar.update(len(futures[future]))
    return total


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise _UsageError(message)


def main(argv: list[str] | None = None) -> int:
    p = _Parser(prog="python -m museum_mj.sweep", description=__doc__.split("\n")[0])
    p.add_argument("--grid", choices=sorted(GRIDS), default="paper")
    p.add_argument("--backend", choices=[*sorted(BACKENDS), "both"], default="both")
    p.add_argument(
        "--modes",
        nargs="+",
        choices=MODES,
        default=list(MODES),
        help="weight policies to run (default: all three)",
    )
    p.add_argument("--episodes", type=int, default=None, help="episodes per configuration")
    p.add_argument("--steps", type=int, default=None, help="control steps per episode")
    p.add_argument("--config", type=Path, default=None, help="TOML scenario overrides")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (default experiments/results/<grid>)",
    )
    p.add_argument("--no-report", action="store_true", help="skip REPORT.md and figures")
    try:
        args = p.parse_args(argv)
        grid = GRIDS[args.grid]
        episodes = args.episodes or grid["episodes"]
        steps = args.steps or grid["steps"]
        if episodes < 1 or steps < 1:
            raise ConfigError("--episodes and --steps: must be positive integers")
        if args.config is not None:
            Scenario.from_toml(args.config)  # fail now, not in a worker
        backends = tuple(sorted(BACKENDS)) if args.backend == "both" else (args.backend,)
        out = args.out or Path("experiments") / "results" / args.grid
        configs = grid_configs(grid["scenarios"], backends, tuple(args.modes))
        n = run_sweep(configs, episodes, steps, out, args.config)
        print(f"museum_mj.sweep: {n} episodes run; results in {out / 'results.jsonl'}")
        if not args.no_report:
            from museum_mj.lab.report import write_report

            print(f"museum_mj.sweep: report {write_report(out)}")
        return 0
    except (_UsageError, ConfigError) as err:
        print(f"museum_mj.sweep: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
