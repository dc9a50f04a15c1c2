"""What every command line shares: one-line errors, exit codes, output-path checks.

Exit status of every `python -m museum_mj.<tool>` (run, sweep, report, fidelity, bench),
decided here once (`cli_main`), with exactly one line on standard error for every failure
and no traceback:
  0  done;
  1  the simulation diverged, a weight policy failed (PolicyError), the executor or a worker
     process failed (ExecutorFailed), the output folder vanished during a sweep, a check of
     the run failed (RunFailed: the bench's two engines gave different results), or an output
     could not be written (disk full, I/O error; the line names the file and the reason): the
     command line was right but the run failed; also a bug of museum_mj ("internal error",
     the traceback with MUSEUM_MJ_TRACEBACK=1);
  2  bad arguments, configuration or output paths (a folder where an output file goes),
     detected before anything is simulated where they can be known in advance;
  130  interrupted (Ctrl-C);
  143  terminated (SIGTERM, e.g. `kill PID`), handled like Ctrl-C: files being written are
     removed, rows already appended are kept.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NoReturn

import numpy as np

from museum_mj.control.policy_values import PolicyError
from museum_mj.control.weighting import make_policy, policy_class
from museum_mj.outcome import check_report_keys
from museum_mj.sim.errors import SimulationDiverged
from museum_mj.sim.scenario import ConfigError, Scenario

# The codes above, for every command's --help.
EXIT_STATUS = (
    "Exit status: 0 done; 1 simulation diverged, a policy failed or an output could not be "
    "written; 2 bad arguments, configuration or output paths (before anything runs); "
    "130 interrupted (Ctrl-C); 143 terminated (SIGTERM)."
)


class UsageError(Exception):
    """A bad command line or output path; reported in one line with exit code 2."""


class OutputError(Exception):
    """An output could not be written (disk full, I/O error); one line, exit code 1."""


class ExecutorFailed(Exception):
    """The executor itself failed (Ray could not start, a worker died); one line, exit 1."""


class RunFailed(Exception):
    """A check of the run failed, e.g. the bench's engines disagree: not a bug of the
    command line, not a result either; one line, exit 1."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise UsageError (one line) instead of printing usage."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread while `cli_main` runs; exit code 143.

    A BaseException, like KeyboardInterrupt, so that no `except Exception` swallows it and
    every `finally` (temporary files, worker pools, Ray tasks) runs on the way out.
    """


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


def cli_main(name: str, body: Callable[[], int], stopped: Callable[[], str] | None = None) -> int:
    """Run a command's `body`, turning each failure into one line on stderr and an exit code.

    The codes are those of the module docstring. While `body` runs (in the main thread),
    SIGTERM raises `Terminated`; the previous handler is restored afterwards.

    Args:
        name: the command's name in the messages, e.g. "museum_mj.run".
        body: parses the arguments, checks them and runs; returns the exit code.
        stopped: what to add to the line on Ctrl-C or SIGTERM, e.g. where the finished
            episodes are kept ("; finished episodes are kept in ...").
    Returns:
        body's code, or 2 (UsageError, ConfigError), 1 (OutputError, OSError,
        SimulationDiverged, PolicyError, ExecutorFailed, RunFailed), 130 (KeyboardInterrupt),
        143 (Terminated). `--help` still exits 0 through SystemExit. Any other exception is a
        bug of museum_mj: one line "internal error" and 1 (the traceback with the
        environment variable MUSEUM_MJ_TRACEBACK=1).
    """
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        return body()
    except (UsageError, ConfigError) as err:
        _say(f"{name}: error: {err}")
        return 2
    except (OutputError, ExecutorFailed, RunFailed) as err:
        _say(f"{name}: error: {err}")
        return 1
    except OSError as err:  # a write no `writing` block named: name the file the error gives
        where = err.filename2 or err.filename
        _say(f"{name}: error: {f'cannot write {where}: ' if where else ''}{_reason(err)}")
        return 1
    except SimulationDiverged as err:
        _say(f"{name}: simulation diverged: {err}")
        return 1
    except PolicyError as err:  # a weight policy broke the episode: the run failed
        _say(f"{name}: error: {err}")
        return 1
    except KeyboardInterrupt:
        _say(f"{name}: interrupted{stopped() if stopped else ''}")
        return 130
    except Terminated:
        _say(f"{name}: terminated{stopped() if stopped else ''}")
        return 143
    except Exception as err:  # a bug of museum_mj: still one line, unless asked for more
        if os.environ.get("MUSEUM_MJ_TRACEBACK"):
            raise
        _say(
            f"{name}: internal error: {type(err).__name__}: {_first_line(err)} (a bug; "
            "MUSEUM_MJ_TRACEBACK=1 shows the traceback)"
        )
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _first_line(err: BaseException) -> str:
    lines = [line for line in str(err).splitlines() if line.strip()]
    return lines[0][:300] if lines else ""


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
    """`check_output_dir` for the folder of the file `path`, which must not be a directory
    or another file that is not a regular one (a device, a pipe: the rename of
    `museum_mj.atomic` would replace it)."""
    if path.is_dir():
        raise UsageError(f"{flag}: {path} is a directory, not a file name")
    if path.exists() and not path.is_file():
        raise UsageError(f"{flag}: {path} is not a regular file (a device or a pipe?)")
    check_output_dir(path.parent, flag)


@contextlib.contextmanager
def writing(path: Path) -> Iterator[None]:
    """Turn an OSError raised inside the block into an OutputError (one line, exit 1).

    The line names the file the error names (`museum_mj.atomic` names the target, not its
    temporary file), else `path` (a file, or the folder a block writes several files in),
    and the reason, e.g. "cannot write out/REPORT.md: No space left on device". A folder
    where a file goes, or a file where a folder goes, is a bad output path instead: a
    UsageError (exit 2), as when it is found before anything runs.
    """
    try:
        yield
    except OSError as err:
        where = err.filename2 or err.filename or path
        if err.errno in (errno.EISDIR, errno.ENOTDIR, errno.EEXIST):  # a bad path, not the disk
            raise UsageError(f"cannot write {where}: {_reason(err)}") from None
        raise OutputError(f"cannot write {where}: {_reason(err)}") from None


def _reason(err: OSError) -> str:
    if err.strerror:
        return err.strerror
    text = str(err.args[0]) if len(err.args) == 1 else str(err)  # OSError("a message")
    lines = [line for line in text.splitlines() if line.strip()]
    return lines[0] if lines else type(err).__name__


def check_mode(mode: str, sc: Scenario) -> None:
    """ConfigError (one line) unless `mode` names a weight policy that can be built for `sc`
    and whose `report()` leaves the row's own keys alone."""
    policy_class(mode)
    try:
        policy = make_policy(mode, sc, [np.random.default_rng(0)])
    except ConfigError:
        raise
    except (Exception, SystemExit) as err:  # a user's class that cannot be built: a bad --mode
        raise ConfigError(f"mode: {mode} cannot be built: {type(err).__name__}: {err}") from None
    check_report_keys(policy, mode, 1)
