"""What the compiled step reads and writes, as three Warp structs, and their host builders.

- `Constants`: the scenario's laws, per-robot sizes, the wall segments, the learner's actions
  and the targets' start uniforms; read, never written.
- `Draws`: one block of `BLOCK` steps of each episode's random numbers, drawn on the host from
  its own streams exactly as the reference's `BlockNoise` refills (`draw_into`).
- `Episodes`: the whole state of E episodes, every array with a leading episode axis: poses,
  targets, the readings, wheels, wander, the policies' state and the metric sums.
- `Link`: where the physics lives when it is not the twin: MuJoCo's own qpos, ctrl and
  mocap arrays, seen in place (`link`), so the kernels read the robots' poses and write the
  wheel and target commands with no copies on the host, and what MuJoCo's checks read
  (qvel, time, warning counters), so that the observe kernel flags a failing episode.

On Warp's CPU device, `array.numpy()` is a view of the same memory: the host reads results
and writes poses (from MuJoCo) without copies.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from museum_mj.control.learner import LearningTrace
from museum_mj.engine._warp import wp
from museum_mj.engine.apf import APFKnots, apf_knots
from museum_mj.engine.arrays import DEVICE
from museum_mj.engine.drive import DriveLaw, drive_law
from museum_mj.engine.learner import LearnerRule, learner_rule
from museum_mj.engine.policies import AllAdjustRule, all_adjust_rule
from museum_mj.engine.world import TargetWalk, target_walk
from museum_mj.engine.world_arrays import BLOCK, draw_block
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.seeding import EpisodeStreams

F64 = wp.float64


@wp.struct
class Constants:
    """What every step reads but never changes. Shapes: R robots, W walls, A actions."""

    knots: APFKnots
    law: DriveLaw
    walk: TargetWalk
    adjust: AllAdjustRule
    learn: LearnerRule
    turn_probability: F64
    strength: F64  # the wander vector's scale
    dt: F64  # s, the control step
    sensing_range: F64  # m
    wheel_radius: wp.array(dtype=F64)  # (R,) m
    axle_length: wp.array(dtype=F64)  # (R,) m
    chassis_radius: wp.array(dtype=F64)  # (R,) m
    max_wheel_speed: wp.array(dtype=F64)  # (R,) rad/s
    walls: wp.array2d(dtype=F64)  # (W, 4) segments x0, y0, x1, y1, m
    actions: wp.array(dtype=F64)  # (A,) the learner's weights
    target_start: wp.array3d(dtype=F64)  # (E, M, 3) the targets' start uniforms


@wp.struct
class Draws:
    """One block of each episode's numbers, index k = step % BLOCK."""

    target_noise: wp.array3d(dtype=F64)  # (E, BLOCK, M) standard normal
    wander_u: wp.array4d(dtype=F64)  # (E, BLOCK, R, 2) uniform
    learner_u: wp.array4d(dtype=F64)  # (E, BLOCK, R, A) uniform, (E, 1, 1, 1) unless learning


@wp.struct
class Episodes:
    """The state of E episodes (`museum_mj.engine.step`'s docstring gives the order)."""

    poses: wp.array3d(dtype=F64)  # (E, R, 3) x, y [m], yaw [rad]
    target_pos: wp.array3d(dtype=F64)  # (E, M, 2) m
    target_heading: wp.array2d(dtype=F64)  # (E, M) rad
    target_xy: wp.array4d(dtype=F64)  # (E, R, M, 2) readings as `engine.sensing.sense_robot`
    target_seen: wp.array3d(dtype=wp.bool)
    robot_xy: wp.array4d(dtype=F64)  # (E, R, R, 2)
    robot_seen: wp.array3d(dtype=wp.bool)
    wall_xy: wp.array4d(dtype=F64)  # (E, R, W, 2)
    wall_seen: wp.array3d(dtype=wp.bool)
    wheels: wp.array3d(dtype=F64)  # (E, R, 2) rad/s, saturated after the act
    push: wp.array3d(dtype=F64)  # (E, R, 2) m, the twin's separation scratch
    wander_heading: wp.array2d(dtype=F64)  # (E, R) rad
    wander_vec: wp.array3d(dtype=F64)  # (E, R, 2)
    weights: wp.array2d(dtype=F64)  # (E, R) the weights in force
    attraction: wp.array3d(dtype=F64)  # (E, R, M) the weights handed to the APF
    was_crowded: wp.array3d(dtype=wp.bool)  # all-adjust (`engine.policies`)
    target_weights: wp.array3d(dtype=F64)
    q: wp.array4d(dtype=F64)  # the learner (`engine.learner`): (E, R, S * S, A) values
    visits: wp.array3d(dtype=wp.int64)
    action: wp.array2d(dtype=wp.int32)
    state: wp.array3d(dtype=wp.int32)
    unchanged: wp.array2d(dtype=wp.int32)
    steps: wp.array(dtype=wp.int32)
    terms: wp.array3d(dtype=F64)
    counts: wp.array2d(dtype=wp.int64)
    window_counts: wp.array3d(dtype=wp.int64)
    window_values: wp.array3d(dtype=F64)
    observers: wp.array2d(dtype=wp.int32)  # (E, M) robots observing each target
    waste_steps: wp.array(dtype=wp.int64)  # (E,) the metric sums
    targets_observed_sum: wp.array(dtype=F64)
    free_robots_sum: wp.array(dtype=F64)
    unneeded_robots_sum: wp.array(dtype=F64)


@wp.struct
class Link:
    """MuJoCo's bound arrays of a batch (strided views of its data, never copied), the
    addresses of each robot's and target's entries in them, what the backend's checks read
    (`MujocoBackend.bound_arrays`) and the flag the observe kernel raises for them."""

    qpos: wp.array2d(dtype=F64)  # (E, nq)
    ctrl: wp.array2d(dtype=F64)  # (E, nu)
    mocap: wp.array3d(dtype=F64)  # (E, nmocap, 3) m
    root_qpos: wp.array(dtype=wp.int32)  # (R,) first qpos address of each free joint
    wheel_ctrl: wp.array2d(dtype=wp.int32)  # (R, 2) left, right motor
    target_mocap: wp.array(dtype=wp.int32)  # (M,)
    qvel: wp.array2d(dtype=F64)  # (E, nv)
    time: wp.array(dtype=F64)  # (E,) s
    warnings: wp.array2d(dtype=wp.int32)  # (E, mjNWARNING) MuJoCo's warning counters
    warnings_seen: wp.array2d(dtype=wp.int64)  # (E, mjNWARNING) their values at reset
    clock_tolerance: F64  # s
    flagged: wp.array(dtype=wp.int32)  # (1,) output: 1 once an episode may fail a check
    first: wp.int32  # the engine's episode e is row e - first of these arrays (a lane's)


_VIEWS = {"qpos": (2, F64), "ctrl": (2, F64), "mocap": (3, F64), "qvel": (2, F64),
          "time": (1, F64), "warnings": (2, wp.int32), "warnings_seen": (2, wp.int64)}  # fmt: skip
_ADDRESSES = {"root_qpos": 1, "wheel_ctrl": 2, "target_mocap": 1}


def link(bound: dict[str, np.ndarray] | None) -> Link:
    """The `Link` of a backend's `bound_arrays()` (or a lane's, whose "first" is its first
    episode), its arrays seen in place; with None an empty one, which the kernels never
    touch."""
    k = Link()
    for key, (dims, dtype) in _VIEWS.items():
        a = None if bound is None else bound[key]
        empty = np.zeros((0,) * dims, dtype=wp.dtype_to_numpy(dtype))
        setattr(k, key, wp.array(empty if a is None else a, dtype=dtype, device=DEVICE,
                                 copy=a is None))  # fmt: skip
    for key, dims in _ADDRESSES.items():
        a = np.zeros((0,) * dims) if bound is None else bound[key]
        setattr(k, key, _array(np.asarray(a, dtype=np.int32), wp.int32))
    k.clock_tolerance = 0.0 if bound is None else float(bound["clock_tolerance"])
    k.flagged = _zeros((1,), wp.int32)
    k.first = 0 if bound is None else int(bound.get("first", 0))
    return k


def _array(values: np.ndarray, dtype: type = F64) -> wp.array:
    return wp.array(np.ascontiguousarray(values), dtype=dtype, device=DEVICE)


def _zeros(shape: tuple[int, ...], dtype: type = F64) -> wp.array:
    return wp.zeros(shape, dtype=dtype, device=DEVICE)


def constants(sc: Scenario, walls: np.ndarray, target_start: np.ndarray) -> Constants:
    """`Constants` of a scenario with walls (W, 4) m and start uniforms (E, M, 3)."""
    c = Constants()
    c.knots = apf_knots(sc.apf, sc.sensing_range)
    c.law = drive_law(sc.drive)
    c.walk = target_walk(sc)
    c.adjust = all_adjust_rule(sc.all_adjust)
    c.learn = learner_rule(sc.learning, LearningTrace.WINDOW)
    c.turn_probability = float(sc.wander.turn_probability)
    c.strength = float(sc.wander.strength)
    c.dt = float(sc.control_dt)
    c.sensing_range = float(sc.sensing_range)
    for key in ("wheel_radius", "axle_length", "chassis_radius", "max_wheel_speed"):
        setattr(c, key, _array(sc.robot_values(key)))
    c.walls = _array(walls)
    c.actions = _array(np.asarray(sc.learning.actions, dtype=float))
    c.target_start = _array(target_start)
    return c


def draws(sc: Scenario, n_episodes: int, learning: bool, step_major: bool = False) -> Draws:
    """Room for one block of draws of n_episodes episodes. The kernels index every array
    [e, k, ...] either way; in memory, each episode's block lies together (for the twin's
    block kernel, which walks one episode's steps k in turn), or with `step_major` each
    step's numbers of every episode (for launches of one step over all episodes, MuJoCo's
    lanes above all: a lane's step then reads its episodes' numbers from a few adjacent
    cache lines, not one line and one page per episode; measured on 100 3t3r episodes in
    lanes, the MuJoCo pipeline 3-6 % faster)."""
    d = Draws()
    n_actions = len(sc.learning.actions)
    room = _step_major if step_major else _zeros
    d.target_noise = room((n_episodes, BLOCK, sc.n_targets))
    d.wander_u = room((n_episodes, BLOCK, sc.n_robots, 2))
    d.learner_u = room(
        (n_episodes, BLOCK, sc.n_robots, n_actions) if learning else (n_episodes, 1, 1, 1)
    )
    return d


def _step_major(shape: tuple[int, ...]) -> wp.array:
    """Zeros of shape (E, K, ...) laid out as (K, E, ...): a view Warp indexes by its strides
    (and keeps the memory alive)."""
    e, k, *rest = shape
    memory = np.zeros((k, e, *rest))
    return wp.array(np.swapaxes(memory, 0, 1), dtype=F64, device=DEVICE, copy=False)


def draw_into(
    d: Draws, sc: Scenario, streams: Sequence[EpisodeStreams], learning: bool, first: int = 0
) -> None:
    """The next block of the numbers of episodes first .. first + len(streams) - 1 (their
    streams), in the reference's order per stream."""
    rows = slice(first, first + len(streams))
    draw_block([s.targets for s in streams], (sc.n_targets,), normal=True,
               out=d.target_noise.numpy()[rows])  # fmt: skip
    draw_block([s.wander for s in streams], (sc.n_robots, 2), out=d.wander_u.numpy()[rows])
    if learning:
        draw_block([s.learner for s in streams], (sc.n_robots, len(sc.learning.actions)),
                   out=d.learner_u.numpy()[rows])  # fmt: skip


def episodes(sc: Scenario, n_episodes: int, n_walls: int, steps: int, learning: bool) -> Episodes:
    """`Episodes` of n_episodes, zero or at their start values; the learner's tables only
    when learning (else one cell each)."""
    e, r, m, w = n_episodes, sc.n_robots, sc.n_targets, n_walls
    p = sc.learning
    size, n_actions = p.max_count + 1, len(p.actions)
    cells = (e, r, size * size) if learning else (e, r, 1)
    windows = max(steps // LearningTrace.WINDOW, 1)
    s = Episodes()
    shapes = {
        "poses": (e, r, 3), "target_pos": (e, m, 2), "target_heading": (e, m),
        "target_xy": (e, r, m, 2), "robot_xy": (e, r, r, 2), "wall_xy": (e, r, w, 2),
        "wheels": (e, r, 2), "push": (e, r, 2), "wander_heading": (e, r),
        "wander_vec": (e, r, 2), "attraction": (e, r, m), "terms": (e, r, 3),
        "window_values": (e, windows, n_actions), "targets_observed_sum": (e,),
        "free_robots_sum": (e,), "unneeded_robots_sum": (e,),
    }  # fmt: skip
    for key, shape in shapes.items():
        setattr(s, key, _zeros(shape))
    for key, shape in {"target_seen": (e, r, m), "robot_seen": (e, r, r),
                       "wall_seen": (e, r, w), "was_crowded": (e, r, m)}.items():  # fmt: skip
        setattr(s, key, _zeros(shape, wp.bool))
    for key, shape in {"action": (e, r), "state": (e, r, 2), "unchanged": (e, r),
                       "steps": (e,), "observers": (e, m)}.items():  # fmt: skip
        setattr(s, key, _zeros(shape, wp.int32))
    longs = {"visits": cells, "counts": (e, n_actions), "waste_steps": (e,),
             "window_counts": (e, windows, n_actions)}  # fmt: skip
    for key, shape in longs.items():
        setattr(s, key, _zeros(shape, wp.int64))
    s.weights = _array(np.ones((e, r)))
    s.target_weights = _array(np.ones((e, r, m)))
    s.q = _array(np.full((*cells, n_actions), float(p.initial_value)))
    return s


def as_numpy(s: Episodes) -> dict[str, np.ndarray]:
    """Copies of every state array by name (for the tests)."""
    return {key: getattr(s, key).numpy().copy() for key in Episodes.vars}
