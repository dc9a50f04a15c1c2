"""Every value a weight policy hands the episode is checked here, once, where it is received.

A plug-in policy (`--mode package.module:Class`) is code the episode does not trust. A NaN
weight would not crash anything: the APF force becomes NaN, the drive law's standstill test
fails and the robot just stops whenever it senses a target, so the row looks plausible. The
controller therefore passes the policy's `weights`, its `update()` result and its optional
`target_weights` through `checked_weights`, runs the policy's methods through
`calling_policy`, and the episode passes its `report()` values through `checked_report`.
Anything unusable stops the episode with a `PolicyError` naming the policy, the episode, its
seed and the control step (exit code 1 on the command line; no row is written).
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from museum_mj.sim.scenario import ConfigError


class PolicyError(RuntimeError):
    """A weight policy raised, or handed the episode a value it cannot use (not an array of
    real numbers, the wrong shape, NaN or infinite, a report value that is not JSON)."""


def _where(seeds: Sequence[int], step: int, episode: int | None) -> str:
    at = "before the first step" if step < 0 else f"at control step {step}"
    if episode is None:
        return f"in the batch of seeds {list(seeds)} {at}"
    return f"in episode {episode} (seed {seeds[episode]}) {at}"


def checked_weights(
    value: Any,
    what: str,
    shape: tuple[int, ...],
    mode: str,
    seeds: Sequence[int],
    step: int,
) -> np.ndarray:
    """`value` as a float array of `shape`, or a PolicyError.

    Args:
        value: what the policy returned (weights are dimensionless).
        what: its name in the message, e.g. "update() weights".
        shape: (E, R) or (E, R, M).
        mode: the policy's mode, e.g. "pkg.mod:Class".
        seeds: the batch's episode seeds (the episode index of the first bad value names one).
        step: control step, 0-based (-1: before the first step).
    """

    def fail(reason: str, episode: int | None = None) -> PolicyError:
        return PolicyError(f"mode {mode}: {what} {reason} {_where(seeds, step, episode)}")

    if value is None:
        raise fail(f"is None, not an array of shape {shape}")
    try:
        array = np.asarray(value)
    except Exception as err:  # ragged lists and objects numpy cannot hold
        raise fail(f"is not an array ({type(err).__name__})") from None
    if array.dtype.kind not in "iuf":
        raise fail(f"holds {array.dtype} values, not real numbers")
    if array.shape != shape:
        raise fail(f"has shape {array.shape}, not {shape}")
    finite = np.isfinite(array)
    if not finite.all():
        first = tuple(int(i) for i in np.argwhere(~finite)[0])
        raise fail(f"holds {array[first].item()!r} for robot {first[1]}", first[0])
    return array if array.dtype == np.float64 else array.astype(np.float64)


@contextlib.contextmanager
def calling_policy(mode: str, method: str, seeds: Sequence[int], step: int) -> Iterator[None]:
    """Turn anything a policy's `method` raises (a bug, `sys.exit`) into a PolicyError;
    a ConfigError (a configuration the policy refuses) passes unchanged."""
    try:
        yield
    except (PolicyError, ConfigError):
        raise
    except (Exception, SystemExit) as err:
        raise PolicyError(
            f"mode {mode}: {method} raised {type(err).__name__}: {err} {_where(seeds, step, None)}"
        ) from None


def checked_report(report: dict[str, Any], mode: str, seed: int) -> None:
    """A PolicyError unless every non-array value of one episode's report is finite JSON."""
    for key, value in report.items():
        if isinstance(value, np.ndarray):
            if value.dtype.kind not in "biuf":
                raise PolicyError(
                    f"mode {mode}: report() array {key!r} holds {value.dtype} values "
                    f"(episode seed {seed})"
                )
            continue
        try:
            json.dumps(value, allow_nan=False)
        except (TypeError, ValueError) as err:
            raise PolicyError(
                f"mode {mode}: report() value {key!r} is not finite JSON ({err}) "
                f"(episode seed {seed})"
            ) from None
