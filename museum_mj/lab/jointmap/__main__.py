"""python -m museum_mj.lab.jointmap design|report: the joint map's command line.

    python -m museum_mj.lab.jointmap design --out experiments/jointmap.toml [--n 128] [--seed 0]
    python -m museum_mj.lab.jointmap report experiments/results/jointmap

`design` writes the sweep grid of a design (`museum_mj.lab.jointmap.space`), `report` the
analysis of its results folder (`museum_mj.lab.jointmap.report`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from museum_mj.lab.cli import EXIT_STATUS, Parser, UsageError, check_output_file, cli_main, writing
from museum_mj.lab.jointmap.space import METHODS, MIN_READINGS, design, header_text, write_grid


def _count(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise UsageError(f"expected an integer, got {text!r}") from None


def main(argv: list[str] | None = None) -> int:
    """The command line: `design` writes a grid, `report` analyses a results folder."""

    def body() -> int:
        p = Parser(
            prog="python -m museum_mj.lab.jointmap",
            description="The joint map of the readings: a global design and its analysis.",
            epilog=EXIT_STATUS,
        )
        sub = p.add_subparsers(dest="command", required=True)
        d = sub.add_parser("design", help="write the sweep grid of a design")
        d.add_argument("--out", type=Path, required=True, help="grid file to write")
        d.add_argument("--n", type=_count, default=MIN_READINGS, help="readings, at least")
        d.add_argument("--seed", type=_count, default=0, help="the design's seed (>= 0)")
        d.add_argument("--method", choices=METHODS, default="morris")
        d.add_argument("--episodes", type=_count, default=40, help="episodes per configuration")
        d.add_argument("--steps", type=_count, default=20000, help="control steps per episode")
        r = sub.add_parser("report", help="JOINTMAP.md, jointmap.csv and figures of a folder")
        r.add_argument("results", type=Path, help="the sweep's output folder")
        r.add_argument("--backend", default=None, help="rows of this backend (default: the one)")
        r.add_argument("--adjust", choices=("holm", "bh"), default="holm")
        args = p.parse_args(argv)
        if args.command == "design":
            return _design(args)
        from museum_mj.lab.jointmap.report import write_jointmap

        if not args.results.is_dir():
            raise UsageError(f"{args.results}: not a folder")
        with writing(args.results):
            print(write_jointmap(args.results, args.backend, args.adjust))
        return 0

    return cli_main("museum_mj.lab.jointmap", body)


def _design(args: Any) -> int:
    if args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    for flag, value in (("--episodes", args.episodes), ("--steps", args.steps)):
        if value < 1:
            raise UsageError(f"{flag}: must be at least 1, got {value}")
    check_output_file(args.out, "--out")
    readings = design(args.method, args.n, args.seed)
    command = (
        f"python -m museum_mj.lab.jointmap design --out {args.out} --n {args.n} "
        f"--seed {args.seed} --method {args.method} --episodes {args.episodes} "
        f"--steps {args.steps}"
    )
    text = header_text(command, args.method, args.seed, len(readings), args.episodes, args.steps)
    with writing(args.out):
        n = write_grid(args.out, readings, args.episodes, args.steps, text)
    print(f"{args.out}: {len(readings)} readings, {n} configurations")
    return 0


if __name__ == "__main__":
    sys.exit(main())
