"""Results folders and grid files from someone else: data to check, never to trust.

A hostile or merely mixed-up folder must not make `report` (or a resuming `sweep`) write
outside it, pool rows that the sweep's own rules keep apart, import a module a row names,
or die with a traceback. Each case asserts the exit code, the one line on standard error,
and that nothing was written (outside the folder, or at all when the folder is refused).

One tiny kinematic sweep (1 target + 2 robots, 2 variants x apf and learning x 2 episodes
of 20 steps, 8 rows) is shared by the module; each test edits a copy. Everything runs
in-process through `main(argv)`.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import tomllib
from pathlib import Path

import pytest

from museum_mj import __version__
from museum_mj.lab import report, sweep
from museum_mj.lab.schema import TOKEN, safe_name
from museum_mj.lab.store import inside
from museum_mj.sim.scenario import ConfigError

GRID = """name = "tiny"
scenarios = ["1t2r"]
groups = ["homogeneous"]
modes = ["apf", "learning"]
backends = ["kinematic"]
episodes = 2
steps = 20

[variants.a]

[variants.b]
sensing_range = 0.6
"""


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("hostile")
    (base / "tiny.toml").write_text(GRID)
    code = sweep.main(
        [str(base / "tiny.toml"), "--out", str(base / "out"), "--workers", "1", "--no-report"]
    )
    assert code == 0
    return base / "out"


@pytest.fixture
def box(swept, tmp_path) -> Path:
    """A copy of the sweep's folder at tmp_path/box/out, beside a file that must stay as is."""
    (tmp_path / "box").mkdir()
    (tmp_path / "box" / "bystander.txt").write_text("not yours\n")
    shutil.copytree(swept, tmp_path / "box" / "out")
    (tmp_path / "box" / "out" / ".lock").unlink(missing_ok=True)
    return tmp_path / "box" / "out"


def snapshot(root: Path) -> dict[str, str]:
    """Every file and link under root -> a hash of its content (or where it points)."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_symlink():
            out[str(p.relative_to(root))] = "-> " + os.readlink(p)
        elif p.is_file():
            out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def rows(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]


def write_rows(folder: Path, found: list[dict]) -> None:
    (folder / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in found))


def manifest(folder: Path) -> dict:
    return json.loads((folder / "configs.json").read_text())


def run_report(folder: Path, capsys, *extra: str) -> tuple[int, list[str]]:
    code = report.main([str(folder), *extra])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err.splitlines()


def refused(folder: Path, capsys, *needles: str, extra: tuple[str, ...] = ()) -> str:
    """Report the folder: exit 2, one line holding every needle, nothing written anywhere."""
    before = snapshot(folder.parents[1])
    code, lines = run_report(folder, capsys, *extra)
    assert code == 2 and len(lines) == 1, (code, lines)
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert snapshot(folder.parents[1]) == before, "a refused report wrote something"
    return lines[0]


# Names from data never become paths outside the folder.


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("fingerprint", "../../evil"),
        ("variant", "../../../x"),
        ("variant", "/tmp/evil"),
        ("backend", "../kinematic"),
        ("grid", ".."),
        ("scenario", "1t2r\n[apf]"),
    ],
)
def test_path_injecting_names_in_rows_are_refused(box, capsys, key, value):
    found = rows(box)
    found[3][key] = value
    write_rows(box, found)
    refused(box, capsys, "results.jsonl line 4", f"{key}: must be")


def test_path_injecting_fingerprint_in_configs_is_refused(box, capsys):
    table = manifest(box)
    table["../../../evil"] = next(iter(table.values()))
    (box / "configs.json").write_text(json.dumps(table))
    refused(box, capsys, "configs.json", "'../../../evil'", "not a configuration fingerprint")


@pytest.mark.parametrize("target", ["configs", "REPORT.md"])
def test_a_link_out_of_the_folder_is_not_written_through(box, capsys, target):
    outside = box.parents[1] / "elsewhere"
    outside.mkdir()
    if target == "configs":
        (box / "configs").symlink_to(outside, target_is_directory=True)
    else:
        (box / "REPORT.md").symlink_to(outside / "REPORT.md")
    refused(box, capsys, f"{target}: would be written outside")
    assert list(outside.iterdir()) == []


@pytest.mark.parametrize(
    ("header", "named"),
    [
        ('[variants."/../../x"]', "'/../../x'"),
        ('[variants."a b"]', "'a b'"),
        ('[variants.".."]', "'..'"),
    ],
)
def test_grid_variant_that_is_not_a_safe_name_is_refused_at_load(tmp_path, capsys, header, named):
    (tmp_path / "g.toml").write_text(GRID.replace("[variants.b]", header))
    code = sweep.main([str(tmp_path / "g.toml"), "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2 and len(lines) == 1, lines
    assert "grid.variants" in lines[0] and named in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.toml"]


def test_grid_name_that_is_not_a_safe_name_is_refused(tmp_path, capsys):
    (tmp_path / "g.toml").write_text(GRID.replace('name = "tiny"', 'name = ".."'))
    code = sweep.main([str(tmp_path / "g.toml"), "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2 and len(lines) == 1 and "grid.name" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.toml"]


def test_names_and_paths_helpers():
    for text in ("../x", "/abs", "a/b", "..", "", "x" * 65, "a\nb", "a b"):
        name = safe_name(text)
        assert TOKEN.fullmatch(name) and name != text
    assert safe_name("fade_035") == "fade_035"
    with pytest.raises(ConfigError, match="outside"):
        inside(Path("/tmp/x"), Path("/tmp/x/../y"))
    assert inside(Path("/tmp/x"), Path("/tmp/x/a/b.png")) == Path("/tmp/x/a/b.png")


# TOML from configs.json is written by a real writer: data cannot add keys or tables.


def test_toml_injection_in_configs_is_written_as_data(box, capsys):
    fp_b = next(fp for fp, e in manifest(box).items() if e["variant"] == "b")
    hostile = {
        "sensing_range": 0.6,
        "x = 1\n[apf]\nrobot_repulsion_range": 9,
        "note": '"\n[learning]\nnearby = 0.9\n#',
        "apf": {"k]\n[y": "v"},
    }
    table = manifest(box)
    table[fp_b]["overrides"] = hostile
    (box / "configs.json").write_text(json.dumps(table))
    code, lines = run_report(box, capsys)
    assert code == 0, lines
    assert tomllib.loads((box / "configs" / f"{fp_b}.toml").read_text()) == hostile


def test_overrides_toml_cannot_hold_are_refused_before_any_write(box, capsys):
    table = manifest(box)
    first, last = sorted(table)  # configs are written in this order: the last one cannot be
    table[first]["overrides"] = {"sensing_range": 0.5}
    table[last]["overrides"] = {"sensing_range": None}
    (box / "configs.json").write_text(json.dumps(table))
    refused(box, capsys, "configs.json", ".overrides", "TOML")


# The sweep's rules: one row per episode, one version, one grid, rows configs.json names.


def test_a_duplicated_row_is_refused_not_counted_twice(box, capsys):
    found = rows(box)
    write_rows(box, [*found, found[2]])
    refused(box, capsys, "one episode twice (lines 3 and 9", f"seed {found[2]['seed']}")


def test_rows_of_another_version_are_refused_unless_allowed(box, capsys):
    found = rows(box)
    found[0]["version"] = "0.1.9"
    write_rows(box, found)
    refused(box, capsys, "museum_mj 0.1.9 and " + __version__, "--allow-versions")
    code, lines = run_report(box, capsys, "--allow-versions")
    assert code == 0, lines
    assert "0.1.9" in (box / "REPORT.md").read_text()


def test_resume_refuses_a_folder_of_another_version(box, capsys):
    """A resume must not skip a seed because another version's row of it exists."""
    found = rows(box)
    for r in found:
        r["version"] = "0.1.9"
    write_rows(box, found[:5])  # seeds are missing: a resume would run them
    grid = box.parents[1] / "tiny.toml"
    grid.write_text(GRID)
    before = snapshot(box.parents[1])
    code = sweep.main([str(grid), "--out", str(box), "--workers", "1", "--no-report"])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2 and len(lines) == 1, lines
    assert f"museum_mj 0.1.9, this is {__version__}" in lines[0], lines[0]
    assert snapshot(box.parents[1]) == before


def test_rows_of_two_grids_are_refused(box, capsys):
    found = rows(box)
    found[5]["grid"] = "other"
    write_rows(box, found)
    refused(box, capsys, "rows of grids 'other' and 'tiny'")


@pytest.mark.parametrize("tool", ["report", "sweep"])
def test_rows_configs_json_does_not_name_are_refused_by_both(box, capsys, tool):
    """A row of another grid of the same name: its configuration is not in configs.json."""
    found = rows(box)
    found[1]["fingerprint"] = "0123456789abcdef"
    write_rows(box, found)
    if tool == "report":
        refused(box, capsys, "another grid (line 2: 0123456789abcdef is not in configs.json")
        return
    grid = box.parents[1] / "tiny.toml"
    grid.write_text(GRID)
    before = snapshot(box.parents[1])
    code = sweep.main([str(grid), "--out", str(box), "--workers", "1", "--no-report"])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith(
        "museum_mj.sweep: error: --out: the folder holds a row of another grid"
    )
    assert "0123456789abcdef is not in configs.json" in lines[0], lines[0]
    assert snapshot(box.parents[1]) == before


def test_a_row_relabelled_as_another_variant_is_refused(box, capsys):
    found = rows(box)
    found[0]["variant"] = "b"  # variant a's configuration under b's name
    write_rows(box, found)
    refused(box, capsys, "mislabelled row (line 1", "in configs.json, not variant 'b'")


def test_without_configs_json_one_name_is_still_one_configuration(box, capsys):
    """Deleting configs.json does not let rows of another configuration in."""
    (box / "configs.json").unlink()
    found = rows(box)
    found[1]["fingerprint"] = "0123456789abcdef"
    write_rows(box, found)
    refused(box, capsys, "two configurations of one name (line 2", "0123456789abcdef")


def test_rows_of_one_configuration_with_another_control_step_are_refused(box, capsys):
    found = rows(box)
    found[7]["control_dt"] = 0.016
    write_rows(box, found)
    refused(box, capsys, "another control_dt or trace_11 (line 8)")


# Rows and configs.json of the wrong types: exit 2 naming the file, the line and the key.


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("waste_time_s", "abc"),
        ("waste_time_s", float("nan")),
        ("waste_time_s", None),
        ("waste_time_s", 1e308),
        ("waste_time_s", 10**400),
        ("waste_time_s", -1.0),
        ("seed", "zero"),
        ("seed", True),
        ("seed", -1),
        ("seed", 1.5),
        ("steps", 0),
        ("mean_free_robots", "many"),
        ("draw_11", "yes"),
        ("control_dt", [0.032]),
        ("trace_11", "garbage"),
        ("trace_11", {"window_steps": "x", "action_counts": [], "values": []}),
        ("trace_11", {"window_steps": 5, "action_counts": [[1, 2], [3]], "values": [[0], [0]]}),
        ("trace_11", {"window_steps": 5, "action_counts": [[1]], "values": [["a"]]}),
        ("learned_weights", [{"(1, 1)": "high"}]),
        ("mode", "apf; rm -rf ~"),
    ],
    ids=lambda v: str(v)[:24],
)
def test_rows_of_wrong_types_exit_2_naming_line_and_key(box, capsys, key, value):
    found = rows(box)
    found[6][key] = value  # a learning row
    write_rows(box, found)
    refused(box, capsys, "results.jsonl line 7", f"{key}: must be")


@pytest.mark.parametrize(
    "line",
    [b'{"seed": ' + b"[" * 100_000 + b"\n", b'{"seed": ' + b"9" * 5000 + b"}\n", b"NaN\n"],
    ids=["deep", "long-integer", "nan"],
)
def test_json_that_python_cannot_parse_exits_2(box, capsys, line):
    (box / "results.jsonl").write_bytes((box / "results.jsonl").read_bytes() + line)
    refused(box, capsys, "results.jsonl line 9", "not a")


def test_a_row_with_half_of_the_sweeps_keys_is_refused(box, capsys):
    found = rows(box)
    del found[0]["version"]
    write_rows(box, found)
    refused(box, capsys, "line 1", "version: missing")


@pytest.mark.parametrize(
    ("edit", "named"),
    [
        (lambda m: list(m), "must be a table of configurations"),
        (lambda m: "configs", "must be a table of configurations"),
        (lambda m: {fp: "a string" for fp in m}, "must be a table"),
        (
            lambda m: {fp: {k: v for k, v in e.items() if k != "scenario"} for fp, e in m.items()},
            "missing 'scenario'",
        ),
        (lambda m: {fp: {**e, "steps": "20"} for fp, e in m.items()}, ".steps: must be"),
        (lambda m: {fp: {**e, "overrides": None} for fp, e in m.items()}, ".overrides: must be"),
        (lambda m: {fp: {**e, "variant": "../x"} for fp, e in m.items()}, ".variant: must be"),
    ],
    ids=["list", "string", "string-entry", "no-scenario", "steps-str", "overrides-null", "variant"],
)
def test_malformed_configs_json_exits_2_naming_the_key(box, capsys, edit, named):
    (box / "configs.json").write_text(json.dumps(edit(manifest(box))))
    refused(box, capsys, "configs.json", named)


def test_configs_json_that_is_not_json_exits_2(box, capsys):
    (box / "configs.json").write_text("[" * 100_000)
    refused(box, capsys, "configs.json", "unreadable")


# Modes named in rows are names: the report never imports them.


def test_modes_named_in_rows_are_never_imported(box, capsys, tmp_path, monkeypatch):
    marker = tmp_path / "imported"
    (tmp_path / "hostile_policy_mod.py").write_text(
        f"open({str(marker)!r}, 'w').write('imported')\nclass Boom:\n    pass\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    found = rows(box)
    extra = [
        {**r, "mode": mode}
        for r in found
        if r["mode"] == "apf"
        for mode in ("os:system", "hostile_policy_mod:Boom", "subprocess:Popen")
    ]
    write_rows(box, found + extra)
    code, lines = run_report(box, capsys)
    assert code == 0, lines
    assert not marker.exists(), "the report imported a module a row names"
    assert "hostile_policy_mod" not in sys.modules
    table = json.loads((box / "summary.json").read_text())["configurations"]
    assert {t["mode"] for t in table} == {
        "apf",
        "learning",
        "os:system",
        "hostile_policy_mod:Boom",
        "subprocess:Popen",
    }


def test_no_pickle_or_eval_reads_data():
    """Rows, manifests and grids are JSON and TOML: nothing in the package unpickles or
    evaluates what it reads."""
    package = Path(__file__).resolve().parents[1] / "museum_mj"
    banned = (
        "import pickle",
        "pickle.load",
        "import shelve",
        "import marshal",
        "yaml.load",
        "eval(",
        "exec(",
        "import dill",
        "import cloudpickle",
    )
    for path in package.rglob("*.py"):
        text = path.read_text()
        for word in banned:
            assert word not in text, f"{path}: {word}"
