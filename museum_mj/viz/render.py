"""Offscreen frames of the museum that tell the story, from any backend's state.

`MuseumRenderer` writes robot poses and target positions into its own MjData, recolours its
own copy of the model, renders with `mujoco.Renderer` (GL backend from `museum_mj.gl`) and
draws a text overlay and a legend with Pillow. What a frame shows:

- each robot in its colour (`RobotSpec.rgba`) with a translucent disc of its sensing range;
- its attraction weight w on the round marker on top: grey level and radius grow with w,
  grey = clip(0.15 + 0.85 (w - 0.5), 0.05, 1) and radius = 0.45 * chassis radius *
  clip(w, 0.5, 1.4), so with the default 0.065 m chassis 0.5 is a small dark-grey dot (grey
  0.15, 0.015 m), 1.0 a mid-grey one (0.58, 0.029 m) and 1.5 a large white one (1.0,
  0.041 m); the all-adjust heuristic's lower weights are darker still, down to 0.05 grey;
- a target is yellow while no robot observes it and magenta while one or more do; a target
  observed by two or more robots (wasted effort) sits on a red ring.

Quality: "fast" keeps arena.xml's CPU settings (no shadows, no multisampling) and draws
cylinders with fewer subdivisions; "high" turns on 4x multisampling and the sun's shadow with
a 2048^2 shadow map. Measured with `museum_mj.lab.bench.measure_fps` at 640x480 on 2 cores
with llvmpipe, a 3-robot museum: "fast" renders about 120 frames/s, 100 frames/s with the
physics step and the H.264 encode; "high" about 19 frames/s.

Frames narrower than tall (side-by-side panels) get a wider vertical field of view, so the
horizontal view stays that of a square frame and the overview still holds the whole museum.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import mujoco
import numpy as np
from PIL import Image, ImageDraw

from museum_mj import gl
from museum_mj.sim.diffdrive import pose_to_free_joint
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.world import TARGET_RGBA, WorldIndex
from museum_mj.viz import overlay
from museum_mj.viz.camera import Camera, project

UNOBSERVED_RGBA = TARGET_RGBA
OBSERVED_RGBA = (0.95, 0.20, 0.80, 1.0)
WASTE_RGBA = (0.90, 0.10, 0.10, 1.0)
SENSING_ALPHA = 0.15
MARKER_RADIUS = 0.45  # of the chassis radius, at weight 1.0
QUALITIES = ("fast", "high")
HEADLIGHT = (0.30, 0.35, 0.0)  # ambient, diffuse, specular of the camera's headlight
SUN_DIFFUSE = 0.35
PLANE_GRID = 1.0  # m, spacing of the quads the floor is drawn with
FAST_STACKS = 4  # quality "fast": subdivisions of cylinders and spheres
HIGH_OFFSAMPLES = 4  # quality "high": multisampling (anti-aliasing) ...
HIGH_SHADOWSIZE = 2048  # ... and the sun's shadow map, pixels per side


def weight_grey(weight: np.ndarray) -> np.ndarray:
    """Grey level in [0.05, 1] of the weight marker for attraction weights (dimensionless)."""
    return np.clip(0.15 + 0.85 * (np.asarray(weight, dtype=float) - 0.5), 0.05, 1.0)


def weight_radius(weight: np.ndarray, chassis_radius: np.ndarray) -> np.ndarray:
    """Radius of the weight marker, m, for chassis radii in m (always inside the chassis)."""
    w = np.clip(np.asarray(weight, dtype=float), 0.5, 1.4)
    return MARKER_RADIUS * np.asarray(chassis_radius, dtype=float) * w


class MarkerPainter:
    """Shows weights and observers by recolouring a model copy: the weight dots' grey level and
    size, observed targets and waste rings. Shared by `MuseumRenderer` and the live viewer;
    the class using it holds `model`, `index`, `scenario`, `_weights` ((R,), NaN at first) and
    `_observers` ((M,), -1 at first)."""

    model: mujoco.MjModel
    index: WorldIndex
    scenario: Scenario
    _weights: np.ndarray
    _observers: np.ndarray

    def _set_weights(self, w: np.ndarray) -> None:
        if np.array_equal(w, self._weights):
            return
        geoms = self.index.weight_marker_geom
        grey = weight_grey(w)
        self.model.geom_rgba[geoms] = np.column_stack([grey, grey, grey, np.ones_like(grey)])
        chassis = self.scenario.robot_values("chassis_radius")
        self.model.geom_size[geoms, 0] = weight_radius(w, chassis)
        self._weights = w.copy()

    def _set_observers(self, seen: np.ndarray) -> None:
        if np.array_equal(seen, self._observers):
            return
        idx = self.index
        self.model.geom_rgba[idx.target_geom] = np.where(
            (seen >= 1)[:, None], OBSERVED_RGBA, UNOBSERVED_RGBA
        )
        self.model.geom_rgba[idx.waste_mark_geom] = np.where(
            (seen >= 2)[:, None], WASTE_RGBA, (*WASTE_RGBA[:3], 0.0)
        )
        self._observers = seen.copy()


class MuseumRenderer(MarkerPainter):
    """Frames of one museum from a fixed camera; holds its own model copy, MjData and GL context.

    Args:
        model, index: from `museum_mj.sim.world.compile_world(scenario)` (the model is copied).
        scenario: the same scenario (robot colours).
        width, height: frame size, pixels; must fit the model's offscreen buffer
            (`<visual><global offwidth offheight>`, 1920x1080 in arena.xml). Multiples of 16
            encode to H.264 without padding.
        camera: a camera name ("overview": the whole museum from above; "perspective") or id.
        quality: "fast" or "high" (see the module docstring).
        legend: draw a colour key in the bottom-right corner.
    Raises:
        ValueError: a size that does not fit, an unknown camera or quality.
        gl.RenderUnavailable: no usable OpenGL backend.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        index: WorldIndex,
        scenario: Scenario,
        width: int = 640,
        height: int = 480,
        camera: str | int = "overview",
        quality: str = "fast",
        legend: bool = True,
    ):
        self.camera_id = check_settings(model, width, height, camera, quality)
        self.model = copy.deepcopy(model)
        self.index = index
        self.scenario = scenario
        self.width, self.height = int(width), int(height)
        self.quality = quality
        self._tune(quality)
        self.data = mujoco.MjData(self.model)
        self._robot_colours()
        self._weights = np.full(scenario.n_robots, np.nan)
        self._observers = np.full(scenario.n_targets, -1)
        gl.select_backend()
        try:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        except Exception as err:  # whatever the GL stack raises, one line for the user
            raise gl.RenderUnavailable(
                f"could not create a {gl.select_backend()} GL context: "
                f"{type(err).__name__}: {err}".replace("\n", " ")
            ) from err
        self._view = mujoco.MjvCamera()
        self._view.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._view.fixedcamid = self.camera_id
        mujoco.mj_forward(self.model, self.data)
        self.camera = Camera.from_data(
            self.model, self.data, self.camera_id, self.width, self.height
        )
        self._font = overlay.font(max(11, self.height // 32))
        self._legend = _legend(overlay.font(max(10, self.height // 40))) if legend else None

    def project(self, world_xyz: np.ndarray) -> np.ndarray:
        """(..., 2) pixel (u, v) of (..., 3) world points, m; see `project`."""
        return project(self.camera, world_xyz)

    def frame(
        self,
        robot_poses: np.ndarray,
        target_positions: np.ndarray,
        weights: np.ndarray | None = None,
        observers: np.ndarray | None = None,
        lines: Sequence[str] = (),
    ) -> np.ndarray:
        """Render one frame.

        Args:
            robot_poses: (R, 3) x [m], y [m], yaw [rad].
            target_positions: (M, 2) x, y [m].
            weights: (R,) positive attraction weights (default 1.0).
            observers: (M,) number of robots observing each target (default 0).
            lines: overlay text, one entry a line, drawn top left.
        Returns:
            (height, width, 3) uint8 RGB.
        """
        sc, idx = self.scenario, self.index
        poses = _array(robot_poses, (sc.n_robots, 3), "robot_poses")
        targets = _array(target_positions, (sc.n_targets, 2), "target_positions")
        w = np.ones(sc.n_robots) if weights is None else _array(weights, (sc.n_robots,), "weights")
        if np.any(w <= 0):
            raise ValueError(f"weights: must be positive, got {w}")
        seen = (
            np.zeros(sc.n_targets, dtype=int)
            if observers is None
            else _array(observers, (sc.n_targets,), "observers").astype(int)
        )
        self.data.qpos[idx.root_qpos[:, None] + np.arange(7)] = pose_to_free_joint(poses)
        self.data.mocap_pos[idx.target_mocap, :2] = targets
        self.data.mocap_pos[idx.target_mocap, 2] = 0.0
        self._set_weights(w)
        self._set_observers(seen)
        mujoco.mj_forward(self.model, self.data)
        self._renderer.update_scene(self.data, camera=self._view)
        image = self._renderer.render()
        if self._legend is not None:
            overlay.paste(
                image,
                self._legend,
                image.shape[1] - self._legend.shape[1] - 6,
                image.shape[0] - self._legend.shape[0] - 6,
            )
        if lines:
            overlay.draw_lines(image, list(lines), self._font)
        return image

    def close(self) -> None:
        """Free the GL context."""
        self._renderer.close()

    def __enter__(self) -> MuseumRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _tune(self, quality: str) -> None:
        """Lighting, field of view and level of detail of this renderer's model copy (before
        the GL context, which reads the quality settings when it is made)."""
        # arena.xml's ambient 0.45 plus two diffuse 0.5 lights from above add up to 1.45 on
        # the top faces the overview camera sees, which washes colours out to near white;
        # these add up to 1.0, so a robot's pixels are its rgba, and drop the specular
        # highlight that a light and a camera both straight above put on every flat top.
        head = self.model.vis.headlight
        head.ambient[:], head.diffuse[:], head.specular[:] = HEADLIGHT
        self.model.light_diffuse[:] = SUN_DIFFUSE
        self.model.light_specular[:] = 0.0
        # A plane's third size is the spacing of the grid it is drawn as. world.py's 0.05 m
        # makes 6400 quads, a third of a frame's time on llvmpipe; under directional lights
        # a coarse grid draws the same pixels (checked: identical frames).
        planes = self.model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
        self.model.geom_size[planes, 2] = PLANE_GRID
        if self.width < self.height:
            # fovy is vertical, so a frame narrower than tall (a side-by-side panel) would crop
            # the museum's sides: widen it until the horizontal view is a square frame's.
            half = np.radians(self.model.cam_fovy[self.camera_id]) / 2
            wide = 2 * np.arctan(np.tan(half) * self.height / self.width)
            self.model.cam_fovy[self.camera_id] = np.degrees(wide)
        q = self.model.vis.quality
        if quality == "fast":
            # Cylinders are drawn with `numstacks` rings per cap and along the side: 16 (the
            # default) cost 40 % of a frame on llvmpipe; 4 changed 1 pixel in a 640x480 frame.
            q.numstacks = min(q.numstacks, FAST_STACKS)
        else:
            q.offsamples, q.shadowsize = HIGH_OFFSAMPLES, HIGH_SHADOWSIZE
            self.model.light_castshadow[:] = True

    def _robot_colours(self) -> None:
        rgba = np.array([r.rgba for r in self.scenario.robots], dtype=float)
        self.model.geom_rgba[self.index.chassis_geom] = rgba
        self.model.geom_rgba[self.index.sensing_range_geom] = np.column_stack(
            [rgba[:, :3], np.full(len(rgba), SENSING_ALPHA)]
        )


def check_settings(
    model: mujoco.MjModel, width: int, height: int, camera: str | int, quality: str
) -> int:
    """The camera id for these renderer settings; ValueError (one line) if they cannot work.

    Cheap (no GL context): callers check the settings before a long run, not after it.
    """
    _check_size(model, width, height)
    if quality not in QUALITIES:
        raise ValueError(f"quality: must be one of {QUALITIES}, got {quality!r}")
    return _camera_id(model, camera)


def _check_size(model: mujoco.MjModel, width: int, height: int) -> None:
    buf_w, buf_h = model.vis.global_.offwidth, model.vis.global_.offheight
    for name, value in (("width", width), ("height", height)):
        if not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{name}: must be a positive integer number of pixels, got {value!r}")
    if width > buf_w or height > buf_h:
        raise ValueError(
            f"frame size {width}x{height} does not fit the offscreen buffer {buf_w}x{buf_h} "
            f"(raise <visual><global offwidth offheight> in assets/mjcf/arena.xml)"
        )


def _camera_id(model: mujoco.MjModel, camera: str | int) -> int:
    names = [model.camera(i).name for i in range(model.ncam)]
    if isinstance(camera, str):
        if camera not in names:
            raise ValueError(f"camera: unknown camera {camera!r}; choose from {names}")
        return names.index(camera)
    if not 0 <= int(camera) < model.ncam:
        raise ValueError(f"camera: id {camera} out of range; the model has {names}")
    return int(camera)


def _array(value: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: must be finite")
    return a


def _legend(font: overlay.Font) -> np.ndarray:
    """The colour key as an (h, w, 4) uint8 RGBA patch, drawn once."""
    size = overlay.line_height(font) - 6  # icon diameter, pixels
    step = size + 4
    greys = weight_grey(np.array([0.5, 1.0, 1.5]))
    rows: list[tuple[str, list[tuple[float, ...]], bool]] = [
        ("unseen", [UNOBSERVED_RGBA], False),
        ("seen", [OBSERVED_RGBA], False),
        ("seen by 2+", [WASTE_RGBA], True),
        ("w .5 1 1.5", [(g, g, g) for g in greys], False),
    ]
    widths = [len(icons) * (size + 2) + 3 + int(font.getlength(label)) for label, icons, _ in rows]
    canvas = Image.new("RGBA", (max(widths) + 12, 8 + step * len(rows)), (0, 0, 0, 150))
    draw = ImageDraw.Draw(canvas)
    for k, (label, icons, ring) in enumerate(rows):
        y = 6 + k * step
        for c, rgb in enumerate(icons):
            x = 6 + c * (size + 2)
            fill = tuple(int(round(255 * v)) for v in rgb[:3])
            if ring:
                draw.ellipse(
                    [x, y, x + size - 1, y + size - 1], outline=fill, width=max(2, size // 4)
                )
            else:
                draw.ellipse([x, y, x + size - 1, y + size - 1], fill=fill)
        draw.text(
            (6 + len(icons) * (size + 2) + 3, y + size / 2),
            label,
            anchor="lm",
            fill=(255, 255, 255, 255),
            font=font,
        )
    return np.asarray(canvas)
