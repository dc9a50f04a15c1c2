"""python -m museum_mj.report DIR: tables, verdicts, figures and REPORT.md from a sweep.

Rows are grouped by configuration fingerprint, mode, backend and engine: different
configurations are never pooled, and rows of the compiled and the reference engine are kept
apart as rows of two backends are (one seed on two engines is two episodes, whose trajectories
part after thousands of steps: pooled, a cell would count the seed twice and the seed-paired
claims would pair rows of different engines). A folder of one engine reads as before: the
engine shows in cell labels (`backend-engine`, e.g. `kinematic-compiled`) only when the folder
holds two. The folder is read under the sweep's own rules (`museum_mj.lab.store`): its rows are
checked against the row schema, and a folder that holds rows of two grids, of two museum_mj
versions (unless --allow-versions), of configurations configs.json does not name, or one
episode twice, is refused in one line (exit 2). Modes named in rows are names, never imported;
every file name made from data is a safe token and lies inside DIR.

For each (variant, backend[-engine]) the paper's five claims get a verdict with its statistic
(`museum_mj.lab.claims`), judged once (`judge`) and passed to the claims, physics and
sensitivity sections; every mean carries a 95 % interval. The metrics in the tables and the
csv are those of `museum_mj.metric_table`, each aggregated as its entry says; a row written
before a metric existed leaves that metric's cell empty. Nothing here imports the physics
(mujoco, dm_control, warp): the report is statistics on JSON. For each configuration the
report prints the `python -m museum_mj.run` command that reproduces one of its episodes,
with the configuration's overrides written to DIR/configs/<fingerprint>.toml.

Written: summary.json, summary.csv, REPORT.md, configs/*.toml, waste_time*.png (Figure 3),
weight_difference*.png (Figures 4 and 5), cooperation_3t3r*.png (the 3 + 3 table), one set
per variant.
"""

from __future__ import annotations

import csv
import io
import json
import shlex
from collections import defaultdict
from pathlib import Path
from typing import Any

from museum_mj import metric_table
from museum_mj.atomic import write_atomic
from museum_mj.lab import claims, figures, physics, sensitivity, stats
from museum_mj.lab.cli import EXIT_STATUS, Parser, cli_main, writing
from museum_mj.lab.figures import plot_trace
from museum_mj.lab.grid import to_toml
from museum_mj.lab.schema import safe_name
from museum_mj.lab.store import config_id, folder_rules, inside, read_manifest, read_rows
from museum_mj.sim.scenario import ConfigError

__all__ = ["plot_trace", "rerun_command", "summarise", "write_report"]

Key = tuple[str, str, str, str]  # (configuration, mode, backend, engine); see store.config_id
PAPER_MODES = claims.MODES
Verdicts = dict[tuple[str, str], list[claims.Verdict]]  # (variant, backend[-engine]) -> five
# How the tables aggregate a metric over a cell's episodes (`metric_table.AGGREGATES`).
INTERVALS = {"mean": stats.mean_interval}


def group_rows(rows: list[dict[str, Any]]) -> dict[Key, list[dict[str, Any]]]:
    groups: dict[Key, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(config_id(r), r["mode"], r["backend"], r["engine"])].append(r)
    return groups


def cells_of(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows as the claims, figures and maps see them: when the rows come from two engines,
    copies whose `backend` is the cell label 'backend-engine' (a safe token), so everything
    grouped by backend keeps the engines apart; else the rows themselves."""
    if len({r["engine"] for r in rows}) < 2:
        return rows
    return [{**r, "backend": f"{r['backend']}-{r['engine']}"} for r in rows]


def _mode_order(modes: set[str]) -> list[str]:
    """The paper's modes in its order, then any others alphabetically."""
    return [m for m in PAPER_MODES if m in modes] + sorted(modes - set(PAPER_MODES))


def _sort_key(row: dict[str, Any]) -> tuple[Any, ...]:
    """Default variant first, then by name; scenario, group, the paper's mode order, backend."""
    variant = row.get("variant", "default")
    mode = row["mode"]
    rank = PAPER_MODES.index(mode) if mode in PAPER_MODES else len(PAPER_MODES)
    return (
        variant != "default",
        variant,
        row["scenario"],
        row["group"],
        rank,
        mode,
        row["backend"],
        row["engine"],
    )


def summarise(groups: dict[Key, list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """One entry per (fingerprint, mode, backend, engine): means with 95 % CI bounds, draw
    rates; the entry names its engine when the groups hold two."""
    table = []
    mixed = len({k[3] for k in groups}) > 1
    for key in sorted(groups, key=lambda k: _sort_key(groups[k][0])):
        rows = groups[key]
        first = rows[0]
        entry: dict[str, Any] = {
            "variant": first.get("variant", "default"),
            "scenario": first["scenario"],
            "group": first["group"],
            "mode": key[1],
            "backend": key[2],
            **({"engine": key[3]} if mixed else {}),
            "fingerprint": first.get("fingerprint", "-"),
            "episodes": len(rows),
            "steps": first["steps"],
        }
        for m in metric_table.metrics():
            name = m.key
            values = [r[name] for r in rows if r.get(name) is not None]
            if values:
                ci = INTERVALS[m.aggregate](values)
                entry[name] = ci.estimate
                entry[f"{name}_ci95"] = [ci.low, ci.high]
        decided = [r["draw_11"] for r in rows if r.get("draw_11") is not None]
        if decided:
            rate = stats.wilson(sum(decided), len(decided))
            entry["draw_rate"] = rate.estimate
            entry["draw_rate_ci95"] = [rate.low, rate.high]
            entry["decided_11"] = len(decided)
        table.append(entry)
    return table


def _cell(t: dict[str, Any], name: str, digits: int) -> str:
    if name not in t:
        return ""
    low, high = t[f"{name}_ci95"]
    return f"{t[name]:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def column(m: metric_table.Metric) -> str:
    """A metric's column heading: its label, and its unit in brackets if it has one."""
    return f"{m.label} [{m.unit}]" if m.unit else m.label


def markdown_table(table: list[dict[str, Any]]) -> str:
    table_metrics = metric_table.metrics()
    head = (
        "| variant | scenario | group | mode | backend | episodes | "
        + "".join(f"{column(m)} | " for m in table_metrics)
        + "(1,1) draws |"
    )
    lines = [head, "|" + "---|" * (7 + len(table_metrics))]
    for t in table:
        draws = ""
        if "draw_rate" in t:
            low, high = t["draw_rate_ci95"]
            draws = (
                f"{100 * t['draw_rate']:.0f} % [{100 * low:.0f}, {100 * high:.0f}] of "
                f"{t['decided_11']}"
            )
        backend = t["backend"] + (f"-{t['engine']}" if "engine" in t else "")
        lines.append(
            f"| {t['variant']} | {t['scenario']} | {t['group']} | {t['mode']} | {backend} "
            f"| {t['episodes']} | "
            + "".join(f"{_cell(t, m.key, m.digits)} | " for m in table_metrics)
            + f"{draws} |"
        )
    return "\n".join(lines)


def csv_table(table: list[dict[str, Any]]) -> str:
    columns = [
        "variant",
        "scenario",
        "group",
        "mode",
        "backend",
        *(["engine"] if any("engine" in t for t in table) else []),
        "fingerprint",
        "episodes",
        "steps",
        *(c for m in metric_table.metrics() for c in (m.key, f"{m.key}_ci95")),
        "draw_rate",
        "draw_rate_ci95",
        "decided_11",
    ]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for t in table:
        writer.writerow(
            {
                k: (" ".join(f"{x:.6g}" for x in v) if isinstance(v, list) else v)
                for k, v in t.items()
            }
        )
    return buffer.getvalue()


def rerun_command(row: dict[str, Any], config_file: Path | None) -> str:
    """The `python -m museum_mj.run` command that reproduces this row's episode, on its engine
    (always named: the default engine is not the one of older rows), every value shell-quoted
    (they come from the results file)."""
    args = ["python", "-m", "museum_mj.run"]
    for flag in ("mode", "scenario", "group", "backend", "engine", "steps", "seed"):
        args += [f"--{flag}", str(row[flag])]
    if config_file is not None:
        args += ["--config", str(config_file)]
    return shlex.join(args + ["--json"])


def write_configs(out: Path, manifest: dict[str, Any], fingerprints: set[str]) -> dict[str, Path]:
    """configs/<fingerprint>.toml for every configuration with overrides; returns the paths."""
    texts: dict[str, tuple[Path, str]] = {}
    for fp in sorted(fingerprints):  # every file checked before the first is written
        overrides = manifest.get(fp, {}).get("overrides")
        if overrides:
            path = inside(out, out / "configs" / f"{safe_name(fp)}.toml")
            try:
                texts[fp] = (path, to_toml(overrides))
            except ConfigError as err:
                raise ConfigError(f"{out / 'configs.json'}: {fp}.overrides: {err}") from None
    for path, text in texts.values():
        write_atomic(path, text)
    return {fp: path for fp, (path, _) in texts.items()}


def _families(rows: list[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """(variant, backend) -> rows: the sets of rows the claims are judged on."""
    out: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        out[(r.get("variant", "default"), r["backend"])].append(r)
    return out


def judge(rows: list[dict[str, Any]]) -> Verdicts:
    """The five verdicts of every (variant, backend) of `rows` (cells, `cells_of`): the one
    place a report judges the claims; every section reads these."""
    return {key: claims.verdicts(family) for key, family in sorted(_families(rows).items())}


def claims_section(
    rows: list[dict[str, Any]], variants: set[str] | None = None, verdicts: Verdicts | None = None
) -> tuple[list[str], dict[str, Any]]:
    """Markdown lines with one verdict line per claim and (variant, backend) of `variants`
    (default: all); the verdicts of every (variant, backend) as JSON. verdicts: `judge(rows)`
    if already made."""
    lines, data = [], {}
    verdicts = judge(rows) if verdicts is None else verdicts
    for (variant, backend), found in sorted(verdicts.items()):
        data[f"{variant}/{backend}"] = {v.claim: [v.verdict, v.statistic] for v in found}
        if variants is not None and variant not in variants:
            continue
        lines += [f"### {variant}, {backend}", ""]
        for v in found:
            lines.append(f"- **{v.claim} {v.verdict}**: {claims.CLAIMS[v.claim]}. {v.statistic}")
        lines.append("")
    return lines, data


def _figures(rows: list[dict[str, Any]], out: Path, variants: set[str]) -> list[str]:
    """The paper's figures for each variant in `variants`."""
    written = []

    def at(name: str) -> Path:
        return inside(out, out / name)

    by_variant: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("variant", "default") in variants:
            by_variant[r.get("variant", "default")].append(r)
    for variant, vrows in sorted(by_variant.items()):
        suffix = "" if len(by_variant) == 1 else f"_{safe_name(variant)}"
        modes = _mode_order({r["mode"] for r in vrows})
        backends = sorted({r["backend"] for r in vrows})
        waste: dict[Any, list[dict[str, Any]]] = defaultdict(list)
        draws: dict[Any, list[dict[str, Any]]] = defaultdict(list)
        coop: dict[Any, list[dict[str, Any]]] = defaultdict(list)
        learning: dict[Any, list[dict[str, Any]]] = defaultdict(list)
        for r in vrows:
            if r["scenario"] == "1t2r" and r["mode"] == "learning" and r.get("trace_11"):
                learning[(r["group"], r["backend"])].append(r)
            if r["scenario"] == "1t2r":
                waste[(r["group"], r["mode"], r["backend"])].append(r)
                if r.get("weight_difference_11") is not None:
                    draws[(r["group"], r["backend"])].append(r)
            elif r["scenario"] == "3t3r":
                coop[(r["mode"], r["backend"])].append(r)
        if waste:
            name = f"waste_time{suffix}.png"
            figures.waste_figure(
                waste, modes, backends, at(name), f"Waste time, 1 target + 2 robots ({variant})"
            )
            written.append(name)
        if draws:
            name = f"weight_difference{suffix}.png"
            figures.draws_figure(
                draws, backends, at(name), f"Learned weights in state (1, 1) ({variant})"
            )
            written.append(name)
        name = f"learning_curves{suffix}.png"
        if learning and figures.learning_curves_figure(
            learning, backends, at(name), f"How the learner settles in state (1, 1) ({variant})"
        ):
            written.append(name)
        if coop:
            name = f"cooperation_3t3r{suffix}.png"
            figures.cooperation_figure(
                coop, modes, backends, at(name), f"3 targets + 3 robots, both groups ({variant})"
            )
            written.append(name)
    return written


def _engine_note(engines: list[str]) -> list[str]:
    """Which engine made the rows, unless all come from the reference engine (as every row
    before the compiled engine does: their reports read as before)."""
    if engines == ["reference"]:
        return []
    if len(engines) == 1:
        return ["", f"**Note:** every row comes from the {engines[0]} engine."]
    return [
        "",
        f"**Note:** rows of the {' and '.join(engines)} engines, never pooled: every cell, "
        "verdict and figure is of one engine, labelled backend-engine.",
    ]


def _physics(rows: list[dict[str, Any]], engines: list[str], verdicts: Verdicts) -> list[str]:
    """The physics-against-twin section (`museum_mj.lab.physics`), once per engine: it pairs
    mujoco and kinematic rows of one engine, never of two. verdicts: `judge` of the cells,
    whose backends are 'backend-engine' when the rows come from two engines."""
    lines = []
    for engine in engines:
        if len(engines) > 1:
            tail = f"-{engine}"
            mine = {
                (variant, backend.removesuffix(tail)): found
                for (variant, backend), found in verdicts.items()
                if backend.endswith(tail)
            }
        else:
            mine = verdicts
        part = physics.section([r for r in rows if r["engine"] == engine], mine)
        if part and len(engines) > 1:
            part = [part[0], "", f"Rows of the {engine} engine.", *part[1:]]
        lines += part
    return lines


def write_report(out: Path, allow_versions: bool = False) -> Path:
    """Write OUT/summary.json, summary.csv, the figures and OUT/REPORT.md; returns its path.

    allow_versions: pool rows of several museum_mj versions (refused by default).
    Raises ConfigError, before anything is written, when OUT has no results, holds anything
    but result rows, or breaks a rule of results folders (`museum_mj.lab.store.folder_rules`:
    two grids, two versions, rows configs.json does not name, an episode twice); and when a
    file would be written outside OUT.
    """
    store = out / "results.jsonl"
    rows, torn = read_rows(store)
    if not rows:
        raise ConfigError(f"no results in {store}")
    manifest = read_manifest(out / "configs.json")
    folder_rules(rows, manifest, str(store), allow_versions=allow_versions)
    for name in ("configs", "summary.json", "summary.csv", "REPORT.md"):
        inside(out, out / name)  # a link out of the folder: refused before anything is written
    versions = sorted({str(r.get("version", "before 0.2")) for r in rows})
    engines = sorted({r["engine"] for r in rows})
    groups = group_rows(rows)
    table = summarise(groups)
    configs = write_configs(out, manifest, {k[0] for k in groups})
    variants = {r.get("variant", "default") for r in rows}
    # A sensitivity grid (many variants): full verdicts and figures for the default reading,
    # and the map of every claim under every variant.
    focus = variants if len(variants) <= 3 or "default" not in variants else {"default"}
    cells = cells_of(rows)
    judged = judge(cells)
    verdict_lines, verdict_data = claims_section(cells, focus, judged)
    figure_names = _figures(cells, out, focus)
    map_lines = sensitivity.section(cells, manifest, out, judged) if len(variants) > 1 else []
    write_atomic(
        inside(out, out / "summary.json"),
        json.dumps({"configurations": table, "claims": verdict_data}, indent=1),
    )
    write_atomic(inside(out, out / "summary.csv"), csv_table(table))
    reruns = []
    for key in sorted(groups, key=lambda k: _sort_key(groups[k][0])):
        row = min(groups[key], key=lambda r: r["seed"])
        cfg = configs.get(key[0])
        backend = key[2] if len(engines) == 1 else f"{key[2]}-{key[3]}"
        reruns.append(
            f"- `{row.get('variant', 'default')}` {row['scenario']} {row['group']} "
            f"{key[1]} {backend} (`{row.get('fingerprint', '-')}`): "
            f"`{rerun_command(row, cfg.relative_to(out) if cfg else None)}`"
        )
    text = "\n".join(
        [
            f"# museum_mj sweep report ({out})",
            "",
            "Generated by `python -m museum_mj.report` from results.jsonl. Means over episodes "
            "with 95 % confidence intervals in brackets (Student t); draw rates with Wilson "
            "intervals; orderings from seed-paired differences."
            + "".join(f" {m.note}" for m in metric_table.metrics() if m.note),
            *(
                [
                    "",
                    "**Note:** results.jsonl ends in a torn line (a run was killed mid-write); "
                    "it is left out.",
                ]
                if torn
                else []
            ),
            *(
                ["", f"**Note:** rows of museum_mj {', '.join(versions)} (--allow-versions)."]
                if len(versions) > 1
                else []
            ),
            *_engine_note(engines),
            "",
            "## The paper's claims",
            "",
            *verdict_lines,
            *map_lines,
            *_physics(rows, engines, judged),
            "## All configurations",
            "",
            markdown_table(table),
            "",
            "## Figures",
            "",
            *[f"![{f}]({f})" for f in figure_names],
            "",
            "## Rerun one episode",
            "",
            "Each command reproduces the configuration's first seed bit for bit (run it from this "
            "folder; `--config` files hold the configuration's overrides).",
            "",
            *reruns,
            "",
        ]
    )
    path = inside(out, out / "REPORT.md")
    write_atomic(path, text)
    return path


def main(argv: list[str] | None = None) -> int:
    """The command line; exit codes as `museum_mj.lab.cli` (1 when a file cannot be written)."""

    def body() -> int:
        p = Parser(
            prog="python -m museum_mj.report",
            description=__doc__.split("\n")[0],
            epilog=EXIT_STATUS,
        )
        p.add_argument("results", type=Path, help="a sweep's output folder (holds results.jsonl)")
        p.add_argument(
            "--allow-versions",
            action="store_true",
            help="pool rows of several museum_mj versions (refused by default)",
        )
        args = p.parse_args(argv)
        if not args.results.is_dir():
            raise ConfigError(f"{args.results}: not a folder")
        with writing(args.results):
            print(write_report(args.results, args.allow_versions))
        return 0

    return cli_main("museum_mj.report", body)
