"""NumPy in, NumPy out: the engine's world functions over a block of steps, for the tests.

The random numbers are drawn beforehand from the episodes' own generators exactly as the
reference draws them, in its order, and handed to the kernels as (E, steps, ...) arrays:
`draw_block` is one refill of `museum_mj.sim.seeding.BlockNoise` for every episode (what the
engine's step will consume block by block), `pre_draw` a run of them, `draw_targets` and
`draw_wander` the draws of the targets' walk and of wander.
Each call runs one thread per episode over all the steps and returns the state after every
step.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence

import numpy as np

from museum_mj.engine import world_kernels as kernels
from museum_mj.engine._warp import wp
from museum_mj.engine.arrays import DEVICE, _in, _out
from museum_mj.engine.world import target_walk
from museum_mj.sim.arena import obstacle_frames, wall_segments
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.seeding import BlockNoise

BLOCK = inspect.signature(BlockNoise).parameters["block"].default  # steps per refill


def blocks(steps: int) -> list[tuple[int, int]]:
    """(first step, length) of each block of draws in a run of `steps` control steps."""
    return [(t0, min(BLOCK, steps - t0)) for t0 in range(0, steps, BLOCK)]


def draw_block(
    generators: Sequence[np.random.Generator],
    shape: tuple[int, ...],
    block: int = BLOCK,
    normal: bool = False,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """(E, block, *shape) the next block of each episode's numbers, uniform in [0, 1) or
    standard normal, exactly as one refill of `BlockNoise(generators, shape, block)`.

    Each episode's numbers are drawn into its row in the order a generator fills a new
    array, into `out` if given: a writable float64 array of that shape, such as the
    `numpy()` view of a Warp array on the CPU, which is returned. A contiguous row is filled
    in place (`out=`); a strided one, as in a step-major `engine.state.draws`, from a
    scratch row.
    """
    size = (len(generators), block, *shape)
    if out is None:
        out = np.empty(size)
    elif out.shape != size or out.dtype != np.float64 or not out.flags.writeable:
        raise ValueError(f"out: need a writable float64 array of shape {size}, got "
                         f"{out.dtype} {out.shape}")  # fmt: skip
    scratch = None if out.flags.c_contiguous else np.empty(size[1:])
    for g, row in zip(generators, out, strict=True):
        into = row if scratch is None else scratch
        if normal:
            g.standard_normal(out=into)
        else:
            g.random(out=into)
        if scratch is not None:
            row[...] = scratch
    return out


def pre_draw(
    generators: Sequence[np.random.Generator],
    shape: tuple[int, ...],
    steps: int,
    normal: bool = False,
) -> np.ndarray:
    """(E, steps, *shape) the numbers `BlockNoise(generators, shape, normal=normal)` hands
    out over its first `steps` steps (whole blocks are drawn, the rest of the last unused)."""
    blocks = [draw_block(generators, shape, normal=normal) for _ in range(-(-steps // BLOCK))]
    return np.concatenate(blocks, axis=1)[:, :steps]


def draw_targets(
    generators: Sequence[np.random.Generator], n_targets: int, steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """The target walk's draws from the episodes' targets streams, in the order of
    `RandomHeadingWalk.reset` and `step`: start uniforms (E, M, 3) and heading steps
    (E, steps, M)."""
    start = np.stack([g.random((n_targets, 3)) for g in generators])
    return start, pre_draw(generators, (n_targets,), steps, normal=True)


def draw_wander(generators: Sequence[np.random.Generator], n_robots: int, steps: int) -> np.ndarray:
    """The wander behaviour's uniforms (E, steps, R, 2) from the episodes' wander streams."""
    return pre_draw(generators, (n_robots, 2), steps)


def target_walk_log(
    sc: Scenario, start: np.ndarray, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (E, steps, M, 2) [m] and headings (E, steps, M) [rad] of the targets after
    each step, from `draw_targets`'s start (E, M, 3) and noise (E, steps, M)."""
    n_episodes, steps, n_targets = noise.shape
    position = _out((n_episodes, n_targets, 2))
    heading = _out((n_episodes, n_targets))
    position_log = _out((n_episodes, steps, n_targets, 2))
    heading_log = _out((n_episodes, steps, n_targets))
    inputs = [_in(start), _in(noise), target_walk(sc), position, heading, position_log,
              heading_log]  # fmt: skip
    wp.launch(kernels.targets_kernel, dim=n_episodes, inputs=inputs, device=DEVICE)
    return position_log.numpy(), heading_log.numpy()


def wander_log(
    sc: Scenario, uniforms: np.ndarray, target_seen: np.ndarray, wheels: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Wander vectors (E, steps, R, 2) (scaled by the strength) and desired headings
    (E, steps, R, 2) [rad] after the vector and after the turn, per step, from a zero
    heading, with uniforms (E, steps, R, 2), target_seen (E, steps, R, M) and the wheel
    speeds (E, steps, R, 2) rad/s whose rotation is dead-reckoned."""
    n_episodes, steps, n_robots, n_targets = target_seen.shape
    vector_log = _out((n_episodes, steps, n_robots, 2))
    heading_log = _out((n_episodes, steps, n_robots, 2))
    inputs = [
        _in(uniforms),
        _in(target_seen, wp.bool),
        _in(wheels),
        float(sc.wander.turn_probability),
        float(sc.wander.strength),
        _in(sc.robot_values("wheel_radius")),
        _in(sc.robot_values("axle_length")),
        float(sc.control_dt),
        _out((n_episodes, n_robots, n_targets), wp.bool),
        _out((n_episodes, n_robots, 2)),
        _out((n_episodes, n_robots)),
        _out((n_episodes, n_robots, 2)),
        vector_log,
        heading_log,
    ]
    wp.launch(kernels.wander_kernel, dim=n_episodes, inputs=inputs, device=DEVICE)
    return vector_log.numpy(), heading_log.numpy()


def twin_log(
    sc: Scenario, poses: np.ndarray, wheels: np.ndarray, walls: np.ndarray | None = None
) -> np.ndarray:
    """Poses (E, steps, R, 3) [m, m, rad] after each twin step from `poses` (E, R, 3) with
    the wheel speeds (E, steps, R, 2) rad/s, saturated first as the backend saturates them,
    inside `walls` (W, 4) segments [m] (default: the scenario's museum's) and out of its
    obstacles."""
    n_episodes, steps, n_robots = wheels.shape[:3]
    poses_log = _out((n_episodes, steps, n_robots, 3))
    per_robot = ("wheel_radius", "axle_length", "chassis_radius", "max_wheel_speed")
    inputs = [
        _in(wheels),
        *(_in(sc.robot_values(k)) for k in per_robot),
        _in(wall_segments(sc.museum) if walls is None else walls),
        _in(obstacle_frames(sc.museum)),
        float(sc.control_dt),
        _out((n_episodes, n_robots, 2)),
        _in(poses),
        _out((n_episodes, n_robots, 2)),
        poses_log,
    ]
    wp.launch(kernels.twin_kernel, dim=n_episodes, inputs=inputs, device=DEVICE)
    return poses_log.numpy()


def metrics_log(target_seen: np.ndarray) -> dict[str, np.ndarray]:
    """The running sums (E, steps) after each step of `EpisodeMetrics.record` for
    target_seen (E, steps, R, M): waste_steps (int), targets_observed_sum,
    free_robots_sum and unneeded_robots_sum."""
    n_episodes, steps, n_robots, n_targets = target_seen.shape
    waste_log = _out((n_episodes, steps), wp.int64)
    sums_log = _out((n_episodes, steps, 3))
    inputs = [
        _in(target_seen, wp.bool),
        _out((n_episodes, n_robots, n_targets), wp.bool),
        _out((n_episodes, n_targets), wp.int32),
        _out((n_episodes,), wp.int64),
        *(_out((n_episodes,)) for _ in range(3)),
        waste_log,
        sums_log,
    ]
    wp.launch(kernels.metrics_kernel, dim=n_episodes, inputs=inputs, device=DEVICE)
    sums = sums_log.numpy()
    return {
        "waste_steps": waste_log.numpy(),
        "targets_observed_sum": sums[..., 0],
        "free_robots_sum": sums[..., 1],
        "unneeded_robots_sum": sums[..., 2],
    }
