"""What every command line shares: one-line errors, exit codes, output-path checks.

Exit status of every `python -m museum_mj.<tool>`, with one line on standard error for every
failure:
  0  done;
  1  the simulation diverged, or an output could not be written (disk full, I/O error): the
     command line was right but the run failed;
  2  bad arguments, configuration or output paths, detected before anything is simulated
     where they can be known in advance;
  130  interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NoReturn

import numpy as np

from museum_mj.control.weighting import make_policy, policy_class
from museum_mj.sim.backends import SimulationDiverged
from museum_mj.sim.scenario import ConfigError, Scenario


class UsageError(Exception):
    """A bad command line or output path; reported in one line with exit code 2."""


class OutputError(Exception):
    """An output could not be written (disk full, I/O error); one line, exit code 1."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise UsageError (one line) instead of printing usage."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def cli_main(name: str, body: Callable[[], int]) -> int:
    """Run a command's `body`, turning each failure into one line on stderr and an exit code.

    Args:
        name: the command's name in the messages, e.g. "museum_mj.run".
        body: parses the arguments, checks them and runs; returns the exit code.
    Returns:
        body's code, or 2 (UsageError, ConfigError), 1 (OutputError, SimulationDiverged),
        130 (KeyboardInterrupt). `--help` still exits 0 through SystemExit.
    """
    try:
        return body()
    except (UsageError, ConfigError) as err:
        _say(f"{name}: error: {err}")
        return 2
    except OutputError as err:
        _say(f"{name}: error: {err}")
        return 1
    except SimulationDiverged as err:
        _say(f"{name}: simulation diverged: {err}")
        return 1
    except KeyboardInterrupt:
        _say(f"{name}: interrupted")
        return 130


def _say(message: str) -> None:
    print(" ".join(message.split()), file=sys.stderr)


def check_output_dir(path: Path, flag: str) -> None:
    """Create the folder `path` if missing and make sure a file can be created in it.

    Raises:
        UsageError naming `flag`: a file in the way, no permission, a read-only file system.
    """
    try:
        if path.exists() and not path.is_dir():
            raise UsageError(f"{flag}: {path} is a file, not a directory")
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as err:
        raise UsageError(f"{flag}: cannot write in {path}: {_reason(err)}") from None


def check_output_file(path: Path, flag: str) -> None:
    """`check_output_dir` for the folder of the file `path`, which must not be a directory."""
    if path.is_dir():
        raise UsageError(f"{flag}: {path} is a directory, not a file name")
    check_output_dir(path.parent, flag)


@contextlib.contextmanager
def writing(path: Path) -> Iterator[None]:
    """Turn an OSError raised inside the block into an OutputError naming `path`."""
    try:
        yield
    except OSError as err:
        raise OutputError(f"cannot write {path}: {_reason(err)}") from None


def _reason(err: OSError) -> str:
    if err.strerror:
        return err.strerror
    lines = [line for line in str(err).splitlines() if line.strip()]
    return lines[0] if lines else type(err).__name__


def check_mode(mode: str, sc: Scenario) -> None:
    """ConfigError (one line) unless `mode` names a weight policy that can be built for `sc`."""
    policy_class(mode)
    try:
        make_policy(mode, sc, [np.random.default_rng(0)])
    except ConfigError:
        raise
    except Exception as err:  # a user's class that cannot be built: a bad --mode
        raise ConfigError(f"mode: {mode} cannot be built: {type(err).__name__}: {err}") from None
