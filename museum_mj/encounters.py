"""python -m museum_mj.encounters GRID.toml: the encounter experiment, resumable.

    python -m museum_mj.encounters experiments/encounters.toml
    python -m museum_mj.encounters experiments/encounters.toml --backend kinematic
    python -m museum_mj.encounters experiments/encounters.toml --report-only

Runs every (reading, group, backend, w1, w2, seed) of the grid still missing from
OUT/results.jsonl (`museum_mj.lab.encounters` gives the grid's keys, the start and the
events), then writes REPORT.md, summary.csv, summary.json and the figures
(`museum_mj.lab.encounter_report`).
"""

from __future__ import annotations

import time
from pathlib import Path

from museum_mj.lab import encounters as enc
from museum_mj.lab.cli import EXIT_STATUS, Parser, UsageError, cli_main, writing
from museum_mj.lab.progress import progress_bar
from museum_mj.lab.store import append_jsonl, folder_lock, inside, repair_torn_tail
from museum_mj.sim.scenario import ConfigError


def run(
    grid_path: Path,
    out: Path | None = None,
    backend: str | None = None,
    report: bool = True,
    dry_run: bool = False,
    learner: Path | None = None,
) -> int:
    """Run what is missing and rebuild the report; returns the encounters run."""
    from museum_mj.atomic import write_atomic

    grid = enc.load_encounter_grid(grid_path)
    configs = enc.configurations(grid)
    if backend is not None and not any(backend in c.reading.backends for c in configs):
        raise ConfigError(f"--backend: no reading of the grid runs on {backend!r}")
    folder = out or Path("experiments/results") / grid.name
    results = folder / "results.jsonl"
    with folder_lock(folder):
        with writing(results):
            repair_torn_tail(results)
        rows = enc.read_encounter_rows(results)
        enc.check_rows(rows, grid, configs)
        tasks = enc.plan(grid, configs, {enc.row_key(r) for r in rows}, backend)
        total = sum(len(w) for _, _, w in tasks)
        print(f"museum_mj.encounters: {total} encounters to run in {len(tasks)} batches "
              f"({len(rows)} already in {results})")  # fmt: skip
        if dry_run:
            return 0
        import json

        with writing(folder):
            text = json.dumps(enc.manifest(configs, grid), indent=1, sort_keys=True)
            write_atomic(inside(folder, folder / "configs.json"), text + "\n")
        start = time.monotonic()
        with progress_bar(total, "encounters", "encounter") as bar:
            for config, b, work in tasks:
                for row in enc.run_batch(config, b, work, grid):
                    with writing(results):
                        append_jsonl(results, row)
                bar.update(len(work))
        if total:
            print(f"museum_mj.encounters: {total} encounters in {time.monotonic() - start:.0f} s")
        if report:
            from museum_mj.lab.encounter_report import write_report

            with writing(folder):
                write_report(folder, grid, learner=learner)
            print(f"museum_mj.encounters: report in {folder / 'REPORT.md'}")
    return total


def main(argv: list[str] | None = None) -> int:
    """The command line; exit codes as `museum_mj.lab.cli`."""
    from museum_mj.sim.backends import BACKENDS

    def body() -> int:
        p = Parser(prog="python -m museum_mj.encounters", description=__doc__.split("\n")[0],
                   epilog=EXIT_STATUS)  # fmt: skip
        p.add_argument("grid", type=Path, help="an encounter grid (TOML)")
        p.add_argument("--out", type=Path, help="results folder (default "
                       "experiments/results/<grid name>)")  # fmt: skip
        p.add_argument("--backend", choices=sorted(BACKENDS), help="run only this backend")
        p.add_argument("--report-only", action="store_true", help="rebuild the report, run nothing")
        p.add_argument("--no-report", action="store_true", help="run, do not rebuild the report")
        p.add_argument("--dry-run", action="store_true", help="say what would run")
        p.add_argument("--learner", type=Path, help="a sweep's results folder: the toy's "
                       "draws beside the learner's of the same reading names")  # fmt: skip
        a = p.parse_args(argv)
        if a.report_only and a.no_report:
            raise UsageError("--report-only and --no-report exclude each other")
        if a.learner is not None and not (a.learner / "results.jsonl").is_file():
            raise UsageError(f"--learner: no {a.learner / 'results.jsonl'}")
        if not a.grid.is_file():
            raise UsageError(f"grid: {a.grid} is not a file")
        if a.report_only:
            from museum_mj.lab.encounter_report import write_report

            grid = enc.load_encounter_grid(a.grid)
            folder = a.out or Path("experiments/results") / grid.name
            if not (folder / "results.jsonl").is_file():
                raise UsageError(f"--report-only: no {folder / 'results.jsonl'}")
            with writing(folder):
                write_report(folder, grid, learner=a.learner)
            print(f"museum_mj.encounters: report in {folder / 'REPORT.md'}")
            return 0
        run(a.grid, a.out, a.backend, not a.no_report, a.dry_run, a.learner)
        return 0

    return cli_main("museum_mj.encounters", body)


if __name__ == "__main__":
    raise SystemExit(main())
