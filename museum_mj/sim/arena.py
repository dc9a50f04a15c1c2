"""The museum's floor plan in one place: its walls, its obstacles and every question the other
modules ask of it.

An `Arena` is a rectangle of outer walls centred on the origin, `width` x `depth` m (x in
[-width / 2, width / 2], y in [-depth / 2, depth / 2]: the inner faces of the walls), and a
set of obstacles: oriented rectangles, each (centre x [m], centre y [m], half length [m],
half width [m], yaw [rad]), that stand on the floor as high as the walls. Interior walls
with doorways, pillars and display cases are all obstacles; rooms are what they enclose.

What every other module asks, answered here for any arena (functions below):

- `wall_segments`: the faces robots sense and are repelled by, (W, 4) x0, y0, x1, y1 [m]:
  the outer walls north, south, east, west, then the four edges of each obstacle;
- `nearest_wall_points`: each robot's nearest point on each face (E, R, W, 2);
- `line_of_sight`: whether an obstacle blocks the view between two points (walls hide
  nothing inside the museum; an obstacle hides what lies behind it: "display cases that
  block the view");
- `contain`: the kinematic twin's contact with the walls and obstacles (a clamp inside the
  outer walls, then out of each obstacle);
- `reflect_targets`: a target's walk mirrored off the outer walls and turned back by
  obstacles;
- `start_cells`, `free`: where robots may start, and free-space tests;
- the MJCF (`museum_mj.sim.world.build_mjcf` calls `obstacle_geoms` and `camera_poses`).

The compiled engine reads the same arrays (`wall_segments`, `obstacle_array`) and applies
the same arithmetic in its kernels; it never calls Python per step.

**Museums**: `SquareRoom` (the paper's 4 m square), `RectangleRoom`, `Gallery` (four rooms
joined by doorways) and `PillarHall` (pillars and display cases). A user's museum is a frozen
dataclass subclassing `Arena` that overrides `width`, `depth` and `obstacles()`, named in a
config as `[arena] kind = "package.module:ClassName"` with its fields beside `kind`.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from museum_mj.sim.errors import ConfigError

MAX_OBSTACLES = 64
_MIN_DIST = 1e-12  # m: guard of a push along a zero offset


@dataclass(frozen=True)
class Arena:
    """A museum's floor plan (module docstring). Subclasses are frozen dataclasses."""

    kind: ClassVar[str] = "arena"

    @property
    def width(self) -> float:
        """Inner extent along x, m."""
        raise NotImplementedError

    @property
    def depth(self) -> float:
        """Inner extent along y, m."""
        raise NotImplementedError

    def obstacles(self) -> np.ndarray:
        """(P, 5) oriented rectangles: centre x, y [m], half length, half width [m], yaw [rad]."""
        return np.zeros((0, 5))

    @property
    def half(self) -> tuple[float, float]:
        """Distances from the centre to the east and the north wall faces, m."""
        return self.width / 2, self.depth / 2


@dataclass(frozen=True)
class SquareRoom(Arena):
    """The paper's museum: a `size` x `size` m square room, no obstacles."""

    size: float = 4.0
    kind: ClassVar[str] = "square"

    @property
    def width(self) -> float:
        return self.size

    @property
    def depth(self) -> float:
        return self.size


@dataclass(frozen=True)
class RectangleRoom(Arena):
    """One `width` x `depth` m room, no obstacles."""

    width: float = 6.0
    depth: float = 4.0
    kind: ClassVar[str] = "rectangle"


def _wall_pieces(start: float, stop: float, doors: list[float], door: float) -> list:
    """(centre, half length) of the pieces of a straight wall from start to stop [m] left
    between doorways `door` m wide centred at `doors`."""
    cuts = [start]
    for d in sorted(doors):
        cuts += [d - door / 2, d + door / 2]
    cuts.append(stop)
    return [((a + b) / 2, (b - a) / 2) for a, b in zip(cuts[::2], cuts[1::2], strict=True) if b > a]


@dataclass(frozen=True)
class Gallery(Arena):
    """Four rooms of a `width` x `depth` m gallery, parted by two interior walls `wall` m
    thick through the centre, one along each axis, each with a doorway `door` m wide in the
    middle of every room's side: every room opens into its two neighbours."""

    width: float = 8.0
    depth: float = 6.0
    door: float = 1.0
    wall: float = 0.1
    kind: ClassVar[str] = "gallery"

    def obstacles(self) -> np.ndarray:
        hx, hy, t = self.width / 2, self.depth / 2, self.wall / 2
        out = [(0.0, c, t, h, 0.0) for c, h in _wall_pieces(-hy, hy, [-hy / 2, hy / 2], self.door)]
        pieces = _wall_pieces(-hx, hx, [-hx / 2, hx / 2], self.door)
        out += [(c, 0.0, h, t, 0.0) for c, h in pieces]
        return np.array(out, dtype=float).reshape(-1, 5)


@dataclass(frozen=True)
class PillarHall(Arena):
    """A `width` x `depth` m hall with four square pillars `pillar` m wide at (+-x, +-y) = a
    third of the hall from its centre and two display cases `case_length` x `case_width` m
    on the north-south axis, each half-way between the centre and a wall."""

    width: float = 6.0
    depth: float = 6.0
    pillar: float = 0.3
    case_length: float = 1.0
    case_width: float = 0.4
    kind: ClassVar[str] = "hall"

    def obstacles(self) -> np.ndarray:
        px, py, p = self.width / 3, self.depth / 3, self.pillar / 2
        out = [(sx * px, sy * py, p, p, 0.0) for sx in (-1, 1) for sy in (-1, 1)]
        cl, cw = self.case_length / 2, self.case_width / 2
        out += [(0.0, s * self.depth / 4, cl, cw, 0.0) for s in (-1, 1)]
        return np.array(out, dtype=float)


ARENAS: dict[str, type[Arena]] = {
    c.kind: c for c in (SquareRoom, RectangleRoom, Gallery, PillarHall)
}


def arena_class(kind: str) -> type[Arena]:
    """A built-in museum by name, or "package.module:ClassName" (an `Arena` dataclass)."""
    if not isinstance(kind, str):
        raise ConfigError(f"arena.kind: must be a name, got {kind!r}")
    if kind in ARENAS:
        return ARENAS[kind]
    module, sep, name = kind.partition(":")
    if not sep or not module or not name:
        raise ConfigError(
            f"arena.kind: unknown museum {kind!r}; choose from {sorted(ARENAS)} or "
            "'package.module:ClassName'"
        )
    try:
        cls = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise ConfigError(f"arena.kind: cannot load {kind!r}: {err}") from None
    if not (isinstance(cls, type) and issubclass(cls, Arena) and dataclasses.is_dataclass(cls)):
        raise ConfigError(f"arena.kind: {kind!r} is not a dataclass subclassing museum_mj Arena")
    return cls


def arena_kind(arena: Arena) -> str:
    """The name `arena_class` takes back: a built-in's kind, else module:qualname."""
    cls = type(arena)
    if ARENAS.get(cls.kind) is cls:
        return cls.kind
    return f"{cls.__module__}:{cls.__qualname__}"


def make_arena(table: Any) -> Arena:
    """An arena from a config table: `kind` and the class's fields (numbers, m)."""
    if isinstance(table, Arena):
        return table
    if not isinstance(table, dict):
        raise ConfigError(f"arena: expected a table with a 'kind', got {table!r}")
    table = dict(table)
    cls = arena_class(table.pop("kind", "square"))
    known = {f.name for f in dataclasses.fields(cls)}
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"arena.{key}: unknown key for {cls.kind!r}; known: {sorted(known)}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"arena.{key}: must be a number, got {value!r}")
    try:
        return cls(**{k: float(v) for k, v in table.items()})
    except TypeError as err:
        raise ConfigError(f"arena: {err}") from None


def validate_arena(arena: Arena, max_size: float) -> None:
    """One-line ConfigError unless the arena's sizes are finite, positive and at most
    max_size m, and its obstacles (at most MAX_OBSTACLES) lie inside its walls."""
    for name, value in (("width", arena.width), ("depth", arena.depth)):
        if not (isinstance(value, int | float) and math.isfinite(value) and 0 < value <= max_size):
            raise ConfigError(
                f"arena.{name}: must be a number in (0, {max_size:g}] m, got {value!r}"
            )
    for f in dataclasses.fields(arena):
        value = getattr(arena, f.name)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise ConfigError(f"arena.{f.name}: must be a finite number, got {value!r}")
        if value <= 0:
            raise ConfigError(f"arena.{f.name}: must be positive, got {value!r}")
    boxes = obstacle_array(arena)
    if len(boxes) > MAX_OBSTACLES:
        raise ConfigError(f"arena: at most {MAX_OBSTACLES} obstacles, got {len(boxes)}")
    if len(boxes) and (not np.isfinite(boxes).all() or (boxes[:, 2:4] <= 0).any()):
        raise ConfigError("arena.obstacles: need finite rectangles with positive half sizes")
    hx, hy = arena.half
    corners = np.abs(_corners(boxes)) if len(boxes) else np.zeros((0, 4, 2))
    if (corners[..., 0] > hx + 1e-9).any() or (corners[..., 1] > hy + 1e-9).any():
        raise ConfigError("arena.obstacles: every obstacle must lie inside the outer walls")


def obstacle_array(arena: Arena) -> np.ndarray:
    """(P, 5) float64 obstacles of an arena (see `Arena.obstacles`)."""
    return np.asarray(arena.obstacles(), dtype=float).reshape(-1, 5)


def obstacle_frames(arena: Arena) -> np.ndarray:
    """(P, 7) obstacles with their frames: centre x, y [m], half length, half width [m], yaw
    [rad], cos and sin of the yaw (math.cos, math.sin: formed once, here, for the reference
    and the compiled engine alike)."""
    boxes = obstacle_array(arena)
    trig = [[math.cos(yaw), math.sin(yaw)] for yaw in boxes[:, 4]]
    return np.concatenate([boxes, np.array(trig, dtype=float).reshape(-1, 2)], axis=1)


def _corners(boxes: np.ndarray) -> np.ndarray:
    """(P, 4, 2) corners of oriented rectangles, counter-clockwise from (+hx, +hy)."""
    c, s = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)
    lx = local[None, :, 0] * boxes[:, None, 2]
    ly = local[None, :, 1] * boxes[:, None, 3]
    x = boxes[:, None, 0] + (c[:, None] * lx - s[:, None] * ly)
    y = boxes[:, None, 1] + (s[:, None] * lx + c[:, None] * ly)
    return np.stack([x, y], axis=-1)


def wall_segments(arena: Arena) -> np.ndarray:
    """(W, 4) faces x0, y0, x1, y1 [m]: north, south, east, west, then 4 edges per obstacle
    (the square museum's first four are `museum_mj.sim.sensing.WALLS`)."""
    hx, hy = arena.half
    outer = [[-hx, hy, hx, hy], [-hx, -hy, hx, -hy], [hx, -hy, hx, hy], [-hx, -hy, -hx, hy]]
    corners = _corners(obstacle_array(arena))
    edges = np.concatenate([corners, np.roll(corners, -1, axis=1)], axis=-1).reshape(-1, 4)
    return np.concatenate([np.array(outer, dtype=float), edges])


def nearest_on_segments(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Each point's nearest point on each segment: points (..., 2), segments (W, 4) ->
    (..., W, 2), m. Axis-parallel segments clamp the free coordinate (exact for the outer
    walls); others project (`museum_mj.engine.geometry.nearest_on_segment`, the same
    arithmetic)."""
    px, py = points[..., None, 0], points[..., None, 1]
    x0, y0, x1, y1 = segments.T
    ex, ey = x1 - x0, y1 - y0
    with np.errstate(invalid="ignore", divide="ignore"):
        t = ((px - x0) * ex + (py - y0) * ey) / (ex * ex + ey * ey)
    t = np.clip(np.nan_to_num(t), 0.0, 1.0)
    qx, qy = x0 + t * ex, y0 + t * ey
    flat_y, flat_x = y0 == y1, (x0 == x1) & (y0 != y1)
    qx = np.where(flat_y, np.clip(px, np.minimum(x0, x1), np.maximum(x0, x1)), qx)
    qy = np.where(flat_y, y0, qy)
    qx = np.where(flat_x, x0, qx)
    qy = np.where(flat_x, np.clip(py, np.minimum(y0, y1), np.maximum(y0, y1)), qy)
    return np.stack([np.broadcast_to(qx, qy.shape), qy], axis=-1)


def nearest_wall_points(arena: Arena, poses: np.ndarray) -> np.ndarray:
    """(E, R, W, 2) world positions of each robot's nearest point on each wall face, m."""
    return nearest_on_segments(poses[..., :2], wall_segments(arena))


def _local(frames: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (...) in each rectangle's frame (`obstacle_frames`): (..., P) coordinates along
    its length and its width, m."""
    dx, dy = x[..., None] - frames[:, 0], y[..., None] - frames[:, 1]
    c, s = frames[:, 5], frames[:, 6]
    return c * dx + s * dy, c * dy - s * dx


def blocked_by(boxes: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...) bool: the segment a-b (..., 2) [m] passes through the inside of an obstacle of
    `boxes` (`obstacle_frames`): Liang-Barsky clipping in each rectangle's frame; touching an
    edge does not block. The same arithmetic as `museum_mj.engine.geometry.blocked`."""
    if len(boxes) == 0:
        return np.zeros(np.broadcast_shapes(a.shape, b.shape)[:-1], dtype=bool)
    ax, ay = _local(boxes, a[..., 0], a[..., 1])
    bx, by = _local(boxes, b[..., 0], b[..., 1])
    enter = np.zeros(np.broadcast_shapes(ax.shape, bx.shape))
    leave = np.ones_like(enter)
    hit = np.ones(enter.shape, dtype=bool)
    for p0, p1, h in ((ax, bx, boxes[:, 2]), (ay, by, boxes[:, 3])):
        d = p1 - p0
        for p, q in ((-d, p0 + h), (d, h - p0)):
            parallel = p == 0
            hit &= ~(parallel & (q <= 0))
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(parallel, 0.0, q / np.where(parallel, 1.0, p))
            enter = np.where(~parallel & (p < 0), np.maximum(enter, t), enter)
            leave = np.where(~parallel & (p > 0), np.minimum(leave, t), leave)
    return (hit & (enter < leave)).any(axis=-1)


def line_of_sight(arena: Arena, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...) bool: nothing blocks the view between a and b (..., 2) [m] (`blocked_by`)."""
    return ~blocked_by(obstacle_frames(arena), np.asarray(a, float), np.asarray(b, float))


def push_out(frames: np.ndarray, xy: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Discs at xy (E, R, 2) of radius (R,) m moved out of each obstacle of `frames`
    (`obstacle_frames`) in turn: a centre inside a rectangle goes to its nearest face (the
    length's on a tie), a disc overlapping one is pushed along the line from the
    rectangle's nearest point to its centre until it touches it. The same arithmetic as
    `museum_mj.engine.twin.push_out_robot`."""
    xy = np.array(xy, dtype=float)
    for cx, cy, hx, hy, _, c, s in frames:
        dx, dy = xy[..., 0] - cx, xy[..., 1] - cy
        lx, ly = c * dx + s * dy, c * dy - s * dx
        near = (np.abs(lx) < hx + radius) & (np.abs(ly) < hy + radius)
        if not near.any():
            continue
        qx, qy = np.clip(lx, -hx, hx), np.clip(ly, -hy, hy)
        vx, vy = lx - qx, ly - qy
        dist = np.hypot(vx, vy)
        inside = (vx == 0) & (vy == 0)
        along_x = inside & (hx - np.abs(lx) <= hy - np.abs(ly))
        along_y = inside & ~along_x
        scale = radius / np.maximum(dist, _MIN_DIST)
        out_x = np.where(along_x, np.where(lx < 0, -1.0, 1.0) * (hx + radius),
                         np.where(along_y, lx, qx + vx * scale))  # fmt: skip
        out_y = np.where(along_y, np.where(ly < 0, -1.0, 1.0) * (hy + radius),
                         np.where(along_x, ly, qy + vy * scale))  # fmt: skip
        move = near & (inside | (dist < radius))
        xy[..., 0] = np.where(move, cx + (c * out_x - s * out_y), xy[..., 0])
        xy[..., 1] = np.where(move, cy + (s * out_x + c * out_y), xy[..., 1])
    return xy


def contain(arena: Arena, xy: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """The twin's contact with the museum: discs at xy (E, R, 2) of radius (R,) m clamped
    inside the outer walls (centre at least a radius from every face), then pushed out of
    the obstacles (`push_out`)."""
    hx, hy = arena.half
    limit = np.stack([hx - radius, hy - radius], axis=-1)  # (R, 2)
    xy = np.clip(xy, -limit, limit)
    frames = obstacle_frames(arena)
    return push_out(frames, xy, radius) if len(frames) else xy


def reflect_targets(arena: Arena, old: np.ndarray, new: np.ndarray, heading: np.ndarray,
                    radius: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Targets moved from old to new (E, M, 2) m with heading (E, M) rad after the outer
    walls' mirror (done by the caller): a target whose disc of `radius` m would enter an
    obstacle stays where it was and turns as if reflected off the face it met (the one whose
    slab it was outside of before). Returns (positions, headings), headings not wrapped."""
    pos, h = np.array(new, dtype=float), np.array(heading, dtype=float)
    for cx, cy, hx, hy, yaw, c, s in obstacle_frames(arena):
        nx, ny = pos[..., 0] - cx, pos[..., 1] - cy
        lx, ly = c * nx + s * ny, c * ny - s * nx
        into = (np.abs(lx) < hx + radius) & (np.abs(ly) < hy + radius)
        if not into.any():
            continue
        ox, oy = old[..., 0] - cx, old[..., 1] - cy
        was_x = np.abs(c * ox + s * oy) >= hx + radius  # it came through a face across x
        turned = np.where(was_x, np.pi - (h - yaw), -(h - yaw)) + yaw
        h = np.where(into, turned, h)
        pos = np.where(into[..., None], old, pos)
    return pos, h


def start_cells(arena: Arena, cell: float) -> tuple[int, int, np.ndarray]:
    """The start grid: (cells along x, cells along y, the indices of the free cells, x
    fastest). As many cells of at least `cell` m as fit along each side, stretched to tile
    the museum; a cell is free when no obstacle touches it (`cell_centres`)."""
    nx, ny = int(arena.width // cell), int(arena.depth // cell)
    index = np.arange(nx * ny)
    frames = obstacle_frames(arena)
    if not len(frames):
        return nx, ny, index
    size = np.array([arena.width / nx, arena.depth / ny])
    centre = cell_centres(arena, nx, ny, index)
    return nx, ny, index[free_of(frames, centre, float(np.hypot(*size)) / 2)]


def cell_centres(arena: Arena, nx: int, ny: int, index: np.ndarray) -> np.ndarray:
    """(K, 2) centres [m] of start cells by index (x fastest) of an nx x ny grid."""
    size = np.array([arena.width / nx, arena.depth / ny])
    half = np.array(arena.half)
    return np.stack([index % nx, index // nx], axis=-1) * size - half + size / 2


def free_of(frames: np.ndarray, xy: np.ndarray, clearance: float | np.ndarray) -> np.ndarray:
    """(...) bool: discs at xy (..., 2) of radius `clearance` m touch no obstacle of
    `frames` (`obstacle_frames`)."""
    if not len(frames):
        return np.ones(xy.shape[:-1], dtype=bool)
    lx, ly = _local(frames, xy[..., 0], xy[..., 1])
    gx = np.maximum(np.abs(lx) - frames[:, 2], 0.0)
    gy = np.maximum(np.abs(ly) - frames[:, 3], 0.0)
    return (np.hypot(gx, gy) >= np.asarray(clearance)[..., None]).all(axis=-1)


def free(arena: Arena, xy: np.ndarray, clearance: float | np.ndarray = 0.0) -> np.ndarray:
    """(...) bool: discs at xy (..., 2) of radius `clearance` m lie inside the outer walls
    and touch no obstacle."""
    xy = np.asarray(xy, dtype=float)
    hx, hy = arena.half
    c = np.asarray(clearance, dtype=float)
    inside = (np.abs(xy[..., 0]) <= hx - c + 1e-12) & (np.abs(xy[..., 1]) <= hy - c + 1e-12)
    return inside & free_of(obstacle_frames(arena), xy, c)


def camera_poses(arena: Arena) -> dict[str, tuple[list[float], str]]:
    """The MJCF cameras that frame the museum whatever its size: name -> (pos [m], xyaxes);
    the paper's 4 m square gets arena.xml's (5.2 m above it, 4.1 m visible at fovy 45)."""
    scale = max(arena.width, arena.depth) / 4.0
    return {
        "overview": ([0.0, 0.0, 5.2 * scale], "1 0 0 0 1 0"),
        "perspective": ([0.0, -4.6 * scale, 3.6 * scale], "1 0 0 0 0.62 0.78"),
    }
