"""Backends as a table: each backend's name, where its class lives, and what it can do.

The lab asks a backend's `Capabilities`, never its name: the sweep decides where a batch runs
from `threads`, the report pairs every `physical` backend with the `twin`, `run --side-by-side`
puts the twin beside a physical backend, fidelity measures steady-state speeds only where the
backend has `chassis_velocity`. A third backend is therefore one module, whose class declares
its `capabilities`, and one `register` line: below for the package's own, or in the user's
code (before the sweep plans; worker processes of the local sweep receive the table).

Entries are lazy, "package.module:Class": this module imports no backend, so the report reads
capabilities from rows' backend names without loading MuJoCo (the classes load when a batch is
built, `museum_mj.sim.backends.make_batch`, which checks that the class declares the
capabilities registered here).
"""

from __future__ import annotations

import contextlib
import importlib
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from museum_mj.sim.errors import ConfigError

THREADS = ("process", "pool")
DEVICES = ("cpu", "gpu")
# The Warp device ("cuda" or "cpu") a backend that can use a GPU is asked for (mjwarp; unset:
# a GPU when present), by `--device` of run and bench; the sweep's workers inherit it.
DEVICE_VARIABLE = "MUSEUM_MJ_DEVICE"
WARP_DEVICES = ("cuda", "cpu")


@dataclass(frozen=True)
class Capabilities:
    """What a backend can do, as the lab asks it.

    Attributes:
        physical: its robots move by simulated contact physics (wheels on a floor); each
            physical backend is paired with the twin in the report's physics section.
        twin: the ideal reference every physical backend is compared with (the kinematic
            unicycle); at most one registered backend is the twin, and it is not physical.
        threads: how a batch uses the cores. "process": one thread per batch, so the sweep
            runs one worker process per core; "pool": one batch steps on a thread pool over
            every core, so the sweep runs such batches one at a time in its own process, and
            the class takes `nthread=` (threads of that pool; a Ray task gets that many CPUs).
        device: where it computes, "cpu" or "gpu".
        chassis_velocity: the class answers `chassis_velocity()` (E, R, 3) from its state.
        float_bits: floating-point width of its state, 64 or 32 bits.
        max_batch: most episodes one batch holds (None: bounded only by memory,
            `museum_mj.sim.limits`).
        opt_in: it runs only where it is named (`--backend NAME`, a grid's backends): it is
            left out of `physical()`'s default list, so `--backend both`, `run
            --side-by-side` and fidelity's defaults never start it (MuJoCo Warp, slow on a
            CPU and a minute of kernel compilation the first time).
    """

    physical: bool
    threads: str
    twin: bool = False
    device: str = "cpu"
    chassis_velocity: bool = False
    float_bits: int = 64
    max_batch: int | None = None
    opt_in: bool = False

    def __post_init__(self) -> None:
        if self.threads not in THREADS:
            raise ValueError(f"threads: one of {THREADS}, got {self.threads!r}")
        if self.device not in DEVICES:
            raise ValueError(f"device: one of {DEVICES}, got {self.device!r}")
        if self.float_bits not in (32, 64):
            raise ValueError(f"float_bits: 32 or 64, got {self.float_bits!r}")
        if self.twin and self.physical:
            raise ValueError("twin: the twin is the non-physical reference, not physical")
        if self.max_batch is not None and self.max_batch < 1:
            raise ValueError(f"max_batch: a positive count or None, got {self.max_batch!r}")


@dataclass(frozen=True)
class Backend:
    """One entry of the table: the backend's name (as rows record it), its class as
    "package.module:Class", and its capabilities."""

    name: str
    target: str
    capabilities: Capabilities


_TABLE: dict[str, Backend] = {}
_CLASSES: dict[str, type] = {}  # classes loaded, or registered as classes


class _Registered(Mapping[str, Backend]):
    """The table as a read-only mapping name -> `Backend`, always current."""

    def __getitem__(self, name: str) -> Backend:
        return _TABLE[name]

    def __iter__(self) -> Iterator[str]:
        return iter(dict(_TABLE))

    def __len__(self) -> int:
        return len(_TABLE)

    def __repr__(self) -> str:
        return f"BACKENDS({list(_TABLE)})"


BACKENDS: Mapping[str, Backend] = _Registered()  # what command lines offer as choices


def register(name: str, target: str | type, capabilities: Capabilities | None = None) -> Backend:
    """Add backend `name`: `target` is its class or "package.module:Class" (loaded when a
    batch is built). A class gives its own `capabilities`; a string needs them here.

    Raises:
        ValueError: a name taken, missing capabilities, or a second twin.
    """
    if name in _TABLE:
        raise ValueError(f"backend {name!r}: already registered as {_TABLE[name].target}")
    cls = None
    if isinstance(target, type):
        cls, capabilities = target, capabilities or getattr(target, "capabilities", None)
        target = f"{cls.__module__}:{cls.__qualname__}"
    if not isinstance(capabilities, Capabilities):
        raise ValueError(f"backend {name!r}: needs its Capabilities")
    if capabilities.twin and any(b.capabilities.twin for b in _TABLE.values()):
        raise ValueError(f"backend {name!r}: {twin()!r} is already the twin")
    found = Backend(name, target, capabilities)
    _TABLE[name] = found
    if cls is not None:
        _CLASSES[name] = cls
    return found


def unregister(name: str) -> None:
    """Remove backend `name` (a test's toy backend, once the test is done)."""
    _TABLE.pop(name, None)
    _CLASSES.pop(name, None)


def names() -> tuple[str, ...]:
    """Every registered backend's name, in registration order."""
    return tuple(_TABLE)


def entry(name: str) -> Backend:
    """The table's entry of `name`; ConfigError naming the choices for an unknown name."""
    if name not in _TABLE:
        raise ConfigError(f"backend: unknown backend {name!r}; choose from {sorted(_TABLE)}")
    return _TABLE[name]


def capabilities(name: str) -> Capabilities:
    """What backend `name` can do (ConfigError for an unknown name)."""
    return entry(name).capabilities


def is_physical(name: str) -> bool:
    """Whether `name` is a registered physical backend (False for a name not registered,
    e.g. rows of a backend this process does not know)."""
    return name in _TABLE and _TABLE[name].capabilities.physical


def physical(opt_in: bool = False) -> tuple[str, ...]:
    """The physical backends, in registration order; those of `Capabilities.opt_in` only with
    `opt_in` True (the report pairs any physical backend whose rows it finds)."""
    return tuple(
        n
        for n, b in _TABLE.items()
        if b.capabilities.physical and (opt_in or not b.capabilities.opt_in)
    )


def twin() -> str:
    """The twin's name: the one non-physical reference backend (ConfigError if none is
    registered)."""
    for n, b in _TABLE.items():
        if b.capabilities.twin:
            return n
    raise ConfigError("backend: no twin registered (a backend with Capabilities(twin=True))")


def paired() -> tuple[str, ...]:
    """The twin, then every physical backend not opt-in: what `--backend both` runs."""
    return (twin(), *physical())


@contextlib.contextmanager
def device(choice: str | None) -> Iterator[None]:
    """While the block runs, ask backends that can use a GPU for Warp device `choice`
    ("cuda" or "cpu"; None changes nothing), through `DEVICE_VARIABLE`, restored after.

    Raises:
        ConfigError: an unknown device.
    """
    if choice is None:
        yield
        return
    if choice not in WARP_DEVICES:
        raise ConfigError(f"--device: one of {WARP_DEVICES}, got {choice!r}")
    before = os.environ.get(DEVICE_VARIABLE)
    os.environ[DEVICE_VARIABLE] = choice
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(DEVICE_VARIABLE, None)
        else:
            os.environ[DEVICE_VARIABLE] = before


def snapshot() -> list[tuple[str, str, Capabilities]]:
    """The table as picklable entries, for worker processes (`restore`)."""
    return [(b.name, b.target, b.capabilities) for b in _TABLE.values()]


def restore(entries: list[tuple[str, str, Capabilities]]) -> None:
    """Register every entry of a `snapshot` not registered yet (a worker process, whose
    imports registered the package's own backends but not a user's)."""
    for name, target, caps in entries:
        if name not in _TABLE:
            register(name, target, caps)


def load(name: str) -> type:
    """The class of backend `name`, imported on first use. TypeError when the class does not
    declare the name and capabilities it was registered with (one table, no stale copy)."""
    b = entry(name)
    if name not in _CLASSES:
        module, _, qualname = b.target.partition(":")
        found: Any = importlib.import_module(module)
        for part in qualname.split("."):
            found = getattr(found, part)
        _CLASSES[name] = found
    cls = _CLASSES[name]
    declared = (getattr(cls, "name", None), getattr(cls, "capabilities", None))
    if declared != (name, b.capabilities):
        raise TypeError(
            f"backend {name!r}: {b.target} declares name {declared[0]!r} and "
            f"{declared[1]}, registered as {name!r} with {b.capabilities}"
        )
    return cls


register(
    "mujoco",
    "museum_mj.sim.backends.mujoco:MujocoBackend",
    Capabilities(physical=True, threads="pool", chassis_velocity=True),
)
register(
    "kinematic",
    "museum_mj.sim.backends.kinematic:KinematicBackend",
    Capabilities(physical=False, twin=True, threads="process"),
)
register(
    "mjwarp",
    "museum_mj.sim.backends.mjwarp:MjwarpBackend",
    Capabilities(physical=True, threads="pool", chassis_velocity=True, float_bits=32, opt_in=True),
)
