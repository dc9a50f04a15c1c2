"""Where the live viewer's text panels and the museum go in its window (pure geometry).

MuJoCo draws the viewer's texts with `mjr_overlay` at fixed grid positions of the window, in
its own bitmap font. `overlay_rects` repeats that function's layout (MuJoCo's
`src/render/render_gl2.c`: 5 px padding, a column `PAD + text width + 8` px wide and
`PAD + lines * char height + (lines - 1) * PAD` px tall, the second column 2 px into the
first) from the font's metrics, so the viewer knows the pixels each panel covers.
`fit_camera` then moves the free camera (same orientation, new look-at point and distance)
until the museum's walls, projected as MuJoCo's camera draws them, lie in the part of the
window the panels leave free.

Rectangles are (left, top, right, bottom) in pixels of the window's scene area, x to the
right and y down from its top-left corner, right and bottom exclusive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from museum_mj.viz.camera import Camera, project

PAD = 5  # px, mjr_overlay's padding round and between its lines
GAP = 8  # px, free space kept between a panel (or the window's edge) and the museum
WALL_HEIGHT = 0.15  # m, top of the walls (assets/mjcf/arena.xml)
WALL_THICKNESS = 0.05  # m

Rect = tuple[int, int, int, int]
Text = tuple[int, int, str, str]  # (mjtFont, mjtGridPos, left column, right column)


@dataclass(frozen=True)
class FontMetrics:
    """The viewer's normal font: `char_widths[c]` px for character code c < 128, and the
    height of a line, px (an `MjrContext`'s charWidth and charHeight at the viewer's scale)."""

    char_widths: tuple[int, ...]
    char_height: int

    def width(self, line: str) -> int:
        """Pixel width of one line (characters outside ASCII count as the widest)."""
        widest = max(self.char_widths)
        return sum(self.char_widths[ord(c)] if ord(c) < 128 else widest for c in line)


@dataclass(frozen=True)
class FreeCamera:
    """MuJoCo's free camera (`mjvCamera` of type mjCAMERA_FREE): degrees and metres."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    def pose(self, fovy: float, width: int, height: int) -> Camera:
        """The camera as `mjv_updateScene` places it (mjv_updateCamera's formulas)."""
        az, el = math.radians(self.azimuth), math.radians(self.elevation)
        forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
        right = np.cross(forward, up)
        pos = np.asarray(self.lookat, dtype=float) - self.distance * forward
        return Camera(pos, np.column_stack([right, up, -forward]), fovy, width, height)

    @classmethod
    def from_pose(cls, pos: np.ndarray, xmat: np.ndarray, floor: float = 0.0) -> FreeCamera:
        """The free camera that sees what a fixed camera at `pos` with orientation `xmat`
        (columns right, up, backwards) sees, looking at the point where its axis meets the
        plane z = `floor` (m)."""
        forward, up = -xmat[:, 2], xmat[:, 1]
        elevation = math.degrees(math.asin(max(-1.0, min(1.0, forward[2]))))
        if abs(forward[2]) > 1 - 1e-9:  # straight down or up: the image's up sets the azimuth
            azimuth = math.degrees(math.atan2(up[1], up[0]) - (0 if forward[2] < 0 else math.pi))
        else:
            azimuth = math.degrees(math.atan2(forward[1], forward[0]))
        distance = (floor - pos[2]) / forward[2] if abs(forward[2]) > 1e-9 else 5.0
        lookat = pos + distance * forward
        return cls(tuple(float(v) for v in lookat), float(distance), azimuth, elevation)

    def to_mjv(self, cam: mujoco.MjvCamera) -> None:
        """Set `cam` (the viewer's camera) to this free camera."""
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance, cam.azimuth, cam.elevation = self.distance, self.azimuth, self.elevation

    @classmethod
    def of_mjv(cls, cam: mujoco.MjvCamera) -> FreeCamera:
        lookat = tuple(float(v) for v in cam.lookat)
        return cls(lookat, float(cam.distance), float(cam.azimuth), float(cam.elevation))


def _column(text: str, metrics: FontMetrics) -> tuple[int, int]:
    """(W, H) of one mjr_overlay column, px (MuJoCo counts at most 500 characters)."""
    text = text[: mujoco.mjMAXOVERLAY]
    lines = text.split("\n")
    width = max(metrics.width(line) for line in lines)
    height = metrics.char_height + (len(lines) - 1) * (PAD + metrics.char_height)
    return PAD + width + 8, PAD + height


def overlay_rects(texts: list[Text], width: int, height: int, metrics: FontMetrics) -> list[Rect]:
    """The pixels mjr_overlay covers for each text of `Handle.set_texts`, in a `width` x
    `height` px scene area; the font must be mjFONT_NORMAL."""
    grid = mujoco.mjtGridPos
    rects = []
    for font, gridpos, left_text, right_text in texts:
        if font != mujoco.mjtFont.mjFONT_NORMAL:
            raise ValueError(f"font: only mjFONT_NORMAL is laid out, got {font}")
        w1, h1 = _column(left_text, metrics)
        w, h = w1, h1
        if right_text:
            w2, h2 = _column(right_text, metrics)
            w, h = w1 - 2 + w2, max(h1, h2)
        left = gridpos in (grid.mjGRID_TOPLEFT, grid.mjGRID_BOTTOMLEFT)
        top = gridpos in (grid.mjGRID_TOPLEFT, grid.mjGRID_TOPRIGHT)
        x0 = PAD if left else width - 1 - PAD - w
        y0 = PAD + 1 if top else height - PAD - h
        rects.append((x0, y0, x0 + w, y0 + h))
    return rects


def arena_corners(half: tuple[float, float]) -> np.ndarray:
    """(8, 3) corners of the box round the museum's walls (outer faces, floor to top), m;
    half: the distances from the centre to the east and north wall faces, m."""
    ex, ey = half[0] + WALL_THICKNESS, half[1] + WALL_THICKNESS
    return np.array([[x, y, z] for x in (-ex, ex) for y in (-ey, ey) for z in (0.0, WALL_HEIGHT)])


def arena_rect(camera: Camera, corners: np.ndarray) -> tuple[float, float, float, float]:
    """The bounding box of the projected corners, px (left, top, right, bottom)."""
    uv = project(camera, corners)
    return (
        float(uv[:, 0].min()),
        float(uv[:, 1].min()),
        float(uv[:, 0].max()),
        float(uv[:, 1].max()),
    )


def free_area(panels: list[Rect], width: int, height: int) -> Rect:
    """The window's part right of the left-hand panels (less `GAP` all round), px."""
    left = max([r[2] for r in panels if r[0] < width / 2], default=0)
    return (left + GAP, GAP, width - GAP, height - GAP)


def frame(
    home: FreeCamera,
    fovy: float,
    width: int,
    height: int,
    texts: list[Text],
    font: FontMetrics,
    corners: np.ndarray,
) -> FreeCamera:
    """The viewer's framing: `home` fitted to the area right of the panels of `texts` in a
    `width` x `height` px scene area (fovy in degrees, corners from `arena_corners`)."""
    panels = overlay_rects(texts, width, height, font)
    return fit_camera(home, fovy, width, height, free_area(panels, width, height), corners)


def fit_camera(
    camera: FreeCamera, fovy: float, width: int, height: int, area: Rect, corners: np.ndarray
) -> FreeCamera:
    """`camera` moved (same azimuth and elevation, new look-at point and distance) so that the
    projected `corners` fill `area` (px) as far as its narrower side allows, centred in it."""
    if area[2] - area[0] <= 2 or area[3] - area[1] <= 2:
        return camera
    cam = camera
    for margin in (0.5, 1.0, 2.0, 4.0):  # px inside the area, against rounding
        inner = (area[0] + margin, area[1] + margin, area[2] - margin, area[3] - margin)
        cam = _fit(camera, fovy, width, height, inner, corners)
        if _inside(arena_rect(cam.pose(fovy, width, height), corners), area):
            break
    return cam


def _fit(
    camera: FreeCamera,
    fovy: float,
    width: int,
    height: int,
    area: tuple[float, float, float, float],
    corners: np.ndarray,
) -> FreeCamera:
    """Newton-like steps: the distance by the ratio of sizes, the look-at point by the
    offset of the centres at the look-at point's depth."""
    target_w, target_h = area[2] - area[0], area[3] - area[1]
    centre = np.array([(area[0] + area[2]) / 2, (area[1] + area[3]) / 2])
    focal = height / 2 / math.tan(math.radians(fovy) / 2)  # px
    cam = camera
    for _ in range(60):
        pose = cam.pose(fovy, width, height)
        box = arena_rect(pose, corners)
        scale = min(target_w / (box[2] - box[0]), target_h / (box[3] - box[1]))
        shift = centre - np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2])
        if abs(scale - 1) < 1e-5 and np.abs(shift).max() < 0.01:
            break
        metres = cam.distance / focal  # per pixel at the look-at point
        right, up = pose.xmat[:, 0], pose.xmat[:, 1]
        lookat = np.asarray(cam.lookat) - right * shift[0] * metres + up * shift[1] * metres
        cam = FreeCamera(
            tuple(float(v) for v in lookat), cam.distance / scale, cam.azimuth, cam.elevation
        )
    return cam


def _inside(box: tuple[float, float, float, float], area: Rect) -> bool:
    return box[0] >= area[0] and box[1] >= area[1] and box[2] <= area[2] and box[3] <= area[3]


def overlaps(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Two (left, top, right, bottom) rectangles share pixels."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
