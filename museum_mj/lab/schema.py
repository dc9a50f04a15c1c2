"""What a result row and a folder's configs.json may hold, checked once, where they are read.

A results folder may come from someone else: its rows are data to check, never to trust.
`row_problem` names the first key of a row that is missing a value of the right type (a
string for a number, a non-integer seed, a garbage `trace_11`, a name that could become a
path); `museum_mj.lab.store.read_rows` refuses the file naming the line and the key.
`manifest_problem` does the same for configs.json. A metric's keys are checked by the kind
its entry of `museum_mj.metric_table` declares (a row without them, written before the
metric existed, still reads). Keys a policy's `report()` adds are kept as they are: nothing
reads them. A row without `engine` (every row written before
issue 14) was made by the NumPy controllers: `read_rows` gives it `ENGINE_OF_OLD_ROWS`.

Names that end up in file names, folders or commands (grid, variant, backend, scenario,
group) are safe tokens (`TOKEN`): letters, digits, '_', '-' and '.', starting with a letter
or digit, at most 64 characters, so never '..', '/' or a TOML or shell control character.
`safe_name` turns any text into such a token (a hash when it is not one already).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable
from typing import Any

from museum_mj import metric_table
from museum_mj.outcome import ENGINES

TOKEN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
TOKEN_RULE = "letters, digits, '_', '-' and '.', starting with a letter or digit, at most 64"
FINGERPRINT = re.compile(r"[0-9a-f]{16}")  # museum_mj.lab.grid.fingerprint
# A built-in mode ('apf', 'all-adjust') or a plug-in 'package.module:ClassName'. Only a name:
# the report never imports it.
MODE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}(:[A-Za-z_][A-Za-z0-9_]{0,99})?")
VERSION = re.compile(r"[A-Za-z0-9][A-Za-z0-9.+_-]{0,63}")
ENGINE_OF_OLD_ROWS = "reference"  # rows before the compiled engine carry no `engine`


def safe_name(text: str) -> str:
    """`text` if it is a safe token, else 'h' and 16 hex digits of its SHA-256."""
    if TOKEN.fullmatch(text):
        return text
    return "h" + hashlib.sha256(text.encode("utf-8", "replace")).hexdigest()[:16]


def show(value: Any) -> str:
    """A value for a one-line message: its repr, cut to 40 characters."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


BIG = 1e100  # larger magnitudes overflow the squares of a variance


def _number(v: Any) -> bool:
    # type(), not isinstance: booleans are not numbers; abs() first: NaN fails it, and
    # math.isfinite would raise on a 400-digit integer
    return type(v) in (int, float) and abs(v) < BIG


def _at_least_0(v: Any) -> bool:
    return _number(v) and v >= 0


def _int_list(v: Any) -> bool:
    return isinstance(v, list) and all(type(x) is int and x >= 0 for x in v)


def _number_list(v: Any) -> bool:
    return isinstance(v, list) and all(_number(x) for x in v)


def _trace(v: Any) -> bool:
    """None, or `museum_mj.control.learner.LearningTrace.episode`: windows of equal width."""
    if v is None:
        return True
    if not isinstance(v, dict) or not {"window_steps", "action_counts", "values"} <= set(v):
        return False
    counts, values = v["action_counts"], v["values"]
    if type(v["window_steps"]) is not int or v["window_steps"] < 1:
        return False
    if not isinstance(counts, list) or not isinstance(values, list) or len(counts) != len(values):
        return False
    if not all(_int_list(c) for c in counts) or not all(_number_list(x) for x in values):
        return False
    return len({len(c) for c in counts} | {len(x) for x in values}) <= 1


def _learned(v: Any) -> bool:
    return v is None or (
        isinstance(v, list)
        and all(isinstance(t, dict) and all(_number(x) for x in t.values()) for t in v)
    )


def _optional(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: v is None or check(v)


def _matches(pattern: re.Pattern[str]) -> Callable[[Any], bool]:
    return lambda v: isinstance(v, str) and pattern.fullmatch(v) is not None


_token = _matches(TOKEN)
NUMBER = "a finite number (|x| < 1e100)"
NAME = f"a name ({TOKEN_RULE} characters)"
# What a metric's row key of each kind (`museum_mj.metric_table.KINDS`) must hold.
KIND_CHECKS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "count": (lambda v: type(v) is int and v >= 0, "a non-negative integer"),
    "number >= 0": (_at_least_0, f"{NUMBER} >= 0"),
    "number >= 0 or null": (_optional(_at_least_0), f"{NUMBER} >= 0 or null"),
    "number": (_number, NUMBER),
    "number or null": (_optional(_number), f"{NUMBER} or null"),
}
# key -> (check, what the key must hold). The first seven but `engine` are in every row.
_IDENTITY: dict[str, tuple[Callable[[Any], bool], str]] = {
    "mode": (_matches(MODE), "a mode name such as 'apf' or 'package.module:ClassName'"),
    "backend": (_token, NAME),
    "engine": (lambda v: v in ENGINES, f"one of {list(ENGINES)}"),
    "scenario": (_token, NAME),
    "group": (_token, NAME),
    "seed": (lambda v: type(v) is int and 0 <= v < 2**63, "an integer in [0, 2**63)"),
    "steps": (lambda v: type(v) is int and v >= 1, "a positive integer"),
    "fingerprint": (_matches(FINGERPRINT), "a configuration fingerprint (16 hex digits)"),
    "grid": (_token, NAME),
    "variant": (_token, NAME),
    "version": (_matches(VERSION), "a version such as '0.2.0'"),
    "control_dt": (lambda v: _number(v) and v > 0, f"{NUMBER} > 0"),
}
_REPORTS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "weight_difference_11": (_optional(_number), f"{NUMBER} or null"),
    "draw_11": (lambda v: v is None or type(v) is bool, "true, false or null"),
    "learned_weights": (_learned, "null or a list of {state: weight} tables"),
    "trace_11": (_trace, "null or {window_steps, action_counts, values} of equal-width windows"),
    "video": (lambda v: v is None or isinstance(v, str), "a file name or null"),
}


def row_schema() -> dict[str, tuple[Callable[[Any], bool], str]]:
    """Every key a row may hold -> (check, what it must hold): what identifies the row, the
    keys of every metric in force (`museum_mj.metric_table`, a registered one's too), then
    the learner's report and the video."""
    metrics = {k: KIND_CHECKS[kind] for k, kind in metric_table.row_keys().items()}
    return {**_IDENTITY, **metrics, **_REPORTS}


ROW_SCHEMA = row_schema()  # the built-in metrics' keys; `row_problem` reads `row_schema()`
# A sweep's rows carry all four, or (museum_mj 0.1) none.
META_KEYS = ("fingerprint", "grid", "variant", "version")


def row_problem(row: dict[str, Any]) -> str | None:
    """The first thing wrong with a row (a missing or mistyped key), or None."""
    for key, (check, rule) in row_schema().items():
        if key in row and not check(row[key]):
            return f"{key}: must be {rule}, got {show(row[key])}"
    present = [k for k in META_KEYS if k in row]
    if present and len(present) < len(META_KEYS):
        missing = [k for k in META_KEYS if k not in row]
        return f"{', '.join(missing)}: missing (a sweep's rows carry {', '.join(META_KEYS)})"
    if row.get("trace_11") is not None and "control_dt" not in row:
        return "control_dt: missing (a row with a trace_11 needs it)"
    return None


MANIFEST_SCHEMA: dict[str, tuple[Callable[[Any], bool], str]] = {
    "variant": (_token, NAME),
    "scenario": (_token, NAME),
    "group": (_token, NAME),
    "steps": (ROW_SCHEMA["steps"][0], "a positive integer"),
    "overrides": (lambda v: isinstance(v, dict), "a table of overrides"),
    "resolved": (lambda v: isinstance(v, dict), "a table of parameters"),
}


def manifest_problem(manifest: Any) -> str | None:
    """The first thing wrong with a parsed configs.json (fingerprint -> its configuration:
    the keys of `MANIFEST_SCHEMA`), or None."""
    if not isinstance(manifest, dict):
        return f"must be a table of configurations (fingerprint -> table), got {show(manifest)}"
    for fp, entry in manifest.items():
        if not FINGERPRINT.fullmatch(fp):
            return f"key {show(fp)}: not a configuration fingerprint (16 hex digits)"
        if not isinstance(entry, dict):
            return f"{fp}: must be a table (variant, scenario, group, ...), got {show(entry)}"
        for key, (check, rule) in MANIFEST_SCHEMA.items():
            if key not in entry:
                return f"{fp}: missing {key!r}"
            if not check(entry[key]):
                return f"{fp}.{key}: must be {rule}, got {show(entry[key])}"
    return None
