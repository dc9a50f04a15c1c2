"""The episode live in MuJoCo's interactive viewer (`mujoco.viewer.launch_passive`).

A `LiveViewer` is an `on_step` callback for `museum_mj.episode.run_episode(s)`: after each
control step it writes episode 0's robot poses and target positions into its own MjData (the
free joints through `museum_mj.sim.diffdrive.pose_to_free_joint`, the targets' mocap bodies),
as `museum_mj.viz.render.MuseumRenderer` does, so both backends are shown the same way, and
waits until the wall clock catches up with the simulation divided by `speed` (the real-time
factor). When the simulation cannot keep that pace it runs as fast as it can, and the pace is
taken up again from there (it never rushes to catch up).

What the window shows, where the viewer allows what the videos carry:

- the same geometry colours and sizes as the videos: each robot in its colour with a
  translucent disc of its sensing range; the weight marker's grey level and radius grow with
  the attraction weight; a target is yellow while unseen, magenta while observed, on a red ring
  while observed by two or more robots (`museum_mj.viz.render` holds the rules);
- text in the viewer's own font (`Handle.set_texts`): time, mode, backend, the requested and
  the achieved speed, each robot's weight and the waste, top left; the colour key, bottom
  left; and each robot's weight as a label beside it (a user-scene geom's label). The
  video's Pillow text and legend patch are not drawn.
- the panels stay off the museum: the camera is framed (`museum_mj.viz.viewer_layout`) so
  that the walls lie right of the panels, and framed again when the window is resized (as
  long as the mouse has not moved the camera). The font's metrics come from the display
  check, which measures MuJoCo's font in the hidden window it opens.
- the panel and the robots' labels always show the same step: both are handed to the viewer
  together, from one snapshot, by a thread of their own (see `_Painter`).
- the videos' "fast" rendering: no shadows, reflections or skybox, coarse floor and cylinder
  meshes (the viewer's Rendering panel turns the effects back on).

The window opens on the view of the scenario's `overview` camera (as a free camera, framed
as above), with the viewer's side panels hidden (Tab and Shift+Tab show them; the mouse moves
the camera as in any MuJoCo viewer). The space
bar pauses and resumes the episode. Closing the window stops the episode: the callback raises
`ViewerClosed`, a KeyboardInterrupt, so `python -m museum_mj.run --viewer` ends as on Ctrl-C
(exit 130, nothing written).

    from museum_mj import Scenario
    from museum_mj.episode import run_episode
    from museum_mj.viz.live import LiveViewer

    sc = Scenario.preset("1t2r")
    with LiveViewer(sc, mode="learning", backend="kinematic", speed=4.0) as viewer:
        result = run_episode(sc, "learning", "kinematic", seed=0, on_step=viewer)

`check_display()` (`museum_mj.viz.display`) says up front, in one line, why no viewer window
can open (no display, no GLFW, no OpenGL window), and measures the font the viewer writes in.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from museum_mj.sim.diffdrive import pose_to_free_joint
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.world import compile_world
from museum_mj.viz import viewer_layout as layout
from museum_mj.viz.display import (  # noqa: F401 (check_display: part of this API)
    FALLBACK_FONT,
    ViewerUnavailable,
    check_display,
    measured_font,
)
from museum_mj.viz.render import (
    FAST_STACKS,
    HEADLIGHT,
    PLANE_GRID,
    SENSING_ALPHA,
    SUN_DIFFUSE,
    MarkerPainter,
)

REFRESH_HZ = 60.0  # at most this many viewer syncs per wall-clock second
RESYNC_S = 0.2  # s behind the requested pace before the pace restarts from the present
LAUNCH_TIMEOUT_S = 30.0  # s for the viewer window to open
PAUSE_POLL_S = 0.05  # s between looks at the pause key while paused
SPACE_KEY = 32  # GLFW key code of the space bar
LABEL_HEIGHT = 0.12  # m above the floor of each robot's weight label
# Scene effects the videos' "fast" quality leaves out; on a CPU renderer (llvmpipe) they cut
# the viewer's frame rate by 2.7x (12 -> 34 frames/s). The viewer's Rendering panel turns
# them back on.
OFF_FLAGS = (
    mujoco.mjtRndFlag.mjRND_SHADOW,
    mujoco.mjtRndFlag.mjRND_REFLECTION,
    mujoco.mjtRndFlag.mjRND_SKYBOX,
)


class ViewerClosed(KeyboardInterrupt):
    """The viewer window was closed before the episode ended (stops it as Ctrl-C does)."""


class LiveViewer(MarkerPainter):
    """An `on_step` callback that shows one episode of a batch in the interactive viewer.

    Args:
        scenario: the episode's scenario (robot colours, sizes, number of robots and targets).
        mode, backend: shown in the text overlay only.
        speed: real-time factor, > 0: 1.0 shows 1 s of museum time per wall-clock second,
            1000 runs as fast as the simulation goes.
        camera: the camera the window opens on ("overview" or "perspective"); the mouse can
            move away from it.
        episode: which episode of the batch to show.
        ui: show the viewer's side panels at start.
    Raises:
        ValueError: a speed that is not a positive finite number, an unknown camera, an
            episode index out of range (at the first step).
        ViewerUnavailable: the window cannot open (see `check_display`).
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        mode: str = "",
        backend: str = "",
        speed: float = 1.0,
        camera: str = "overview",
        episode: int = 0,
        ui: bool = False,
    ):
        if isinstance(speed, bool) or not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed: must be a positive real-time factor, got {speed!r}")
        if episode < 0:
            raise ValueError(f"episode: must be a non-negative index, got {episode}")
        self.scenario, self.mode, self.backend = scenario, mode, backend
        self.speed, self.episode = float(speed), int(episode)
        self.model, self.index = compile_world(scenario)
        self.camera_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self.camera_id < 0:
            names = [self.model.camera(i).name for i in range(self.model.ncam)]
            raise ValueError(f"camera: unknown camera {camera!r}; choose from {names}")
        self.data = mujoco.MjData(self.model)
        self._free = self.index.root_qpos[:, None] + np.arange(7)
        self._look()
        self._weights = np.full(scenario.n_robots, np.nan)
        self._observers = np.full(scenario.n_targets, -1)
        self._set_observers(np.zeros(scenario.n_targets, dtype=int))
        self._set_weights(np.ones(scenario.n_robots))
        self._paused = False
        self._origin: tuple[float, float] | None = None  # (wall clock, museum time) of the pace
        self._start: tuple[float, float] | None = None  # the same at the first step
        self._paused_s = 0.0  # wall-clock time spent paused, s
        self._last_sync = -math.inf
        self._last_time = 0.0  # museum time of the last state shown, s
        self.font = measured_font()
        mujoco.mj_forward(self.model, self.data)  # cam_xpos, cam_xmat (mj_camlight)
        self._home = layout.FreeCamera.from_pose(
            self.data.cam_xpos[self.camera_id], self.data.cam_xmat[self.camera_id].reshape(3, 3)
        )
        self._fovy = float(self.model.vis.global_.fovy)
        self._corners = layout.arena_corners(scenario.museum.half)
        self._framed: tuple[tuple[int, int], layout.FreeCamera] | None = None
        self.handle, self._threads = _launch(self.model, self.data, self._key, ui)
        self._texts = [LEGEND]
        with self.handle.lock():
            for flag in OFF_FLAGS:
                self.handle.user_scn.flags[flag] = 0
            self._frame()
        self.handle.set_texts(self._texts)
        self.handle.sync()
        self._painter = _Painter(self._paint)

    def __call__(self, view: Any) -> None:
        """Show the state after one control step (a `museum_mj.episode.StepView`), on pace.

        Raises:
            ViewerClosed: the window was closed.
        """
        if not self.handle.is_running():
            raise ViewerClosed("the viewer window was closed")
        now = time.monotonic()
        if self._origin is None:
            self._origin = self._start = (now, view.time)
        if now - self._last_sync >= 1.0 / REFRESH_HZ:
            self._show(view, now)
        while self._paused and self.handle.is_running():
            pause_start = time.monotonic()
            time.sleep(PAUSE_POLL_S)
            self._paused_s += time.monotonic() - pause_start
            self._origin = (time.monotonic(), view.time)
        wall, museum = self._origin
        due = wall + (view.time - museum) / self.speed
        now = time.monotonic()
        if due > now:
            time.sleep(due - now)
        elif now - due > RESYNC_S:
            self._origin = (now, view.time)

    @property
    def achieved_speed(self) -> float:
        """Museum seconds shown per wall-clock second since the first step, pauses excluded."""
        if self._start is None:
            return math.nan
        wall = time.monotonic() - self._start[0] - self._paused_s
        return (self._last_time - self._start[1]) / wall if wall > 0 else math.nan

    def layout(self) -> dict[str, Any]:
        """Where the texts last handed to the viewer and the museum's walls lie in the window
        now: "viewport" (width, height), "panels" and "arena" (left, top, right, bottom), px."""
        with self.handle.lock():
            viewport = self.handle.viewport
            size = (int(viewport.width), int(viewport.height))
            cam = layout.FreeCamera.of_mjv(self.handle.cam)
            texts = list(self._texts)
        pose = cam.pose(self._fovy, *size)
        return {
            "viewport": size,
            "panels": layout.overlay_rects(texts, *size, self.font),
            "arena": layout.arena_rect(pose, self._corners),
        }

    def close(self) -> None:
        """Close the window and wait for the viewer's threads to end."""
        self._painter.close(LAUNCH_TIMEOUT_S)
        self.handle.close()
        for thread in self._threads:
            thread.join(LAUNCH_TIMEOUT_S)

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _show(self, view: Any, now: float) -> None:
        e = self.episode
        if not 0 <= e < view.robot_poses.shape[0]:
            raise ValueError(
                f"episode: {e} out of range for a batch of {view.robot_poses.shape[0]}"
            )
        self._last_time = view.time
        self._painter.show(
            _Snapshot(
                view.time,
                np.array(view.robot_poses[e], dtype=float),
                np.array(view.target_positions[e], dtype=float),
                np.array(view.weights[e], dtype=float),
                np.array(view.observers[e], dtype=int),
                self.achieved_speed,
            )
        )
        self._last_sync = now

    def _paint(self, snap: _Snapshot) -> None:
        """Hand one snapshot to the viewer (in the painter's thread): the panel first, then
        the state and the robots' labels, then sync. set_texts returns as soon as the viewer
        has taken the previous texts for a frame; the sync that follows at once lands before
        the next frame, which so shows this snapshot's texts with this snapshot's robots."""
        texts = [status_text(snap, self.mode, self.backend, self.speed), LEGEND]
        self.handle.set_texts(texts)
        with self.handle.lock():
            self._texts = texts
            self.data.qpos[self._free] = pose_to_free_joint(snap.poses)
            self.data.mocap_pos[self.index.target_mocap, :2] = snap.targets
            self.data.mocap_pos[self.index.target_mocap, 2] = 0.0
            self.data.time = snap.time
            self._set_weights(snap.weights)
            self._set_observers(snap.observers)
            self._label_robots(snap.poses, snap.weights)
            self._frame()
            mujoco.mj_forward(self.model, self.data)
        self.handle.sync()

    def _frame(self) -> None:
        """Frame the camera so that the walls lie right of the panels (under the viewer's
        lock): at the start, and again when the window's size changes, unless the mouse has
        moved the camera since the last framing."""
        viewport = self.handle.viewport
        if viewport is None or viewport.width <= 0 or viewport.height <= 0:
            return
        size = (int(viewport.width), int(viewport.height))
        if self._framed is not None:
            framed_size, framed_cam = self._framed
            moved = (
                self.handle.cam.type != mujoco.mjtCamera.mjCAMERA_FREE
                or layout.FreeCamera.of_mjv(self.handle.cam) != framed_cam
            )
            if moved or framed_size == size:
                return
        texts = framed_texts(self.scenario, self.mode, self.backend, self.speed)
        cam = layout.frame(self._home, self._fovy, *size, texts, self.font, self._corners)
        cam.to_mjv(self.handle.cam)
        self._framed = (size, layout.FreeCamera.of_mjv(self.handle.cam))

    def _label_robots(self, poses: np.ndarray, weights: np.ndarray) -> None:
        """Each robot's weight as a text label beside it (invisible user-scene geoms)."""
        scn = self.handle.user_scn
        chassis = self.scenario.robot_values("chassis_radius")
        for r, (pose, w) in enumerate(zip(poses, weights, strict=True)):
            geom = scn.geoms[r]
            mujoco.mjv_initGeom(
                geom,
                mujoco.mjtGeom.mjGEOM_SPHERE,
                np.array([0.005, 0.0, 0.0]),
                np.array([pose[0] + chassis[r], pose[1] + chassis[r], LABEL_HEIGHT]),
                np.eye(3).ravel(),
                np.zeros(4, dtype=np.float32),
            )
            geom.label = f"r{r} w {float(w):.2f}"
        scn.ngeom = len(poses)

    def _key(self, keycode: int) -> None:
        if keycode == SPACE_KEY:
            self._paused = not self._paused

    def _look(self) -> None:
        """Robot colours, the renderer's lighting and its "fast" level of detail on this
        viewer's model (see `museum_mj.viz.render.MuseumRenderer._tune`)."""
        m, idx = self.model, self.index
        rgba = np.array([r.rgba for r in self.scenario.robots], dtype=float)
        m.geom_rgba[idx.chassis_geom] = rgba
        m.geom_rgba[idx.sensing_range_geom] = np.column_stack(
            [rgba[:, :3], np.full(len(rgba), SENSING_ALPHA)]
        )
        head = m.vis.headlight
        head.ambient[:], head.diffuse[:], head.specular[:] = HEADLIGHT
        m.light_diffuse[:] = SUN_DIFFUSE
        m.light_specular[:] = 0.0
        m.geom_size[m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE, 2] = PLANE_GRID
        m.vis.quality.numstacks = min(m.vis.quality.numstacks, FAST_STACKS)


def status_text(snap: _Snapshot, mode: str, backend: str, speed: float) -> layout.Text:
    """The status panel (top left) for one snapshot: labels and values, one per line."""
    labels = ["time", "mode", "backend", "speed"]
    values = [
        f"{snap.time:.1f} s",
        mode,
        backend,
        f"{speed:g}x (achieved {snap.achieved:.2f}x)",
    ]
    for r, w in enumerate(snap.weights):
        labels.append(f"robot {r} weight")
        values.append(f"{w:.2f}")
    waste = int((snap.observers >= 2).sum())
    labels.append("waste")
    values.append(f"{waste} target(s) seen by 2+ robots" if waste else "none")
    return (
        int(mujoco.mjtFont.mjFONT_NORMAL),
        int(mujoco.mjtGridPos.mjGRID_TOPLEFT),
        "\n".join(labels),
        "\n".join(values),
    )


def framed_texts(scenario: Scenario, mode: str, backend: str, speed: float) -> list[layout.Text]:
    """The texts the camera is framed for: the widest the status can become in an episode of
    `scenario` (so that the camera does not move when a value grows) and the colour key."""
    widest = _Snapshot(
        99999.9,
        np.zeros((scenario.n_robots, 3)),
        np.zeros((scenario.n_targets, 2)),
        np.full(scenario.n_robots, 99.99),
        np.full(scenario.n_targets, 2),
        9999.99,
    )
    return [status_text(widest, mode, backend, speed), LEGEND]


_KEY = (
    ("target", "yellow: unseen"),
    ("", "magenta: seen"),
    ("red ring", "seen by 2+ robots (waste)"),
    ("dot", "robot's weight: 1 grey,"),
    ("", ".5 small dark, 1.5 large white"),
    ("space", "pause / resume"),
)
# The colour key (bottom left), in lines narrower than the status panel above it.
LEGEND: layout.Text = (
    int(mujoco.mjtFont.mjFONT_NORMAL),
    int(mujoco.mjtGridPos.mjGRID_BOTTOMLEFT),
    "\n".join(k for k, _ in _KEY),
    "\n".join(v for _, v in _KEY),
)


@dataclass(frozen=True)
class _Snapshot:
    """What one shown step puts on the screen (episode `LiveViewer.episode` of the batch)."""

    time: float  # museum time, s
    poses: np.ndarray  # (R, 3) x, y (m), heading (rad)
    targets: np.ndarray  # (M, 2) m
    weights: np.ndarray  # (R,)
    observers: np.ndarray  # (M,) robots observing each target
    achieved: float  # achieved real-time factor


class _Painter:
    """Hands snapshots to the viewer from a thread of its own, newest first.

    set_texts waits for the viewer's next frame (30-80 ms on a CPU renderer), which the episode
    must not: `show` only leaves the latest snapshot here, and the thread paints the newest
    whenever the viewer has taken the previous one (older ones are dropped, never shown late).
    """

    def __init__(self, paint: Any):
        self._paint = paint
        self._pending: _Snapshot | None = None
        self._stop = False
        self._ready = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="museum_mj-viewer-painter")
        self._thread.daemon = True
        self._thread.start()

    def show(self, snapshot: _Snapshot) -> None:
        with self._ready:
            self._pending = snapshot
            self._ready.notify()

    def close(self, timeout: float) -> None:
        """Stop the thread, waiting at most `timeout` s for the snapshot it paints."""
        with self._ready:
            self._stop = True
            self._ready.notify()
        self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            with self._ready:
                self._ready.wait_for(lambda: self._stop or self._pending is not None)
                if self._stop:
                    return
                snapshot, self._pending = self._pending, None
            self._paint(snapshot)


def _launch(
    model: mujoco.MjModel, data: mujoco.MjData, key: Any, ui: bool
) -> tuple[Any, list[threading.Thread]]:
    """`mujoco.viewer.launch_passive`, with a timeout and its thread's failure as one line.

    launch_passive opens the window in a thread of its own and waits for it without a timeout;
    an error in that thread would leave it waiting forever. Here it runs in a helper thread
    while this one watches for the window, for an exception in the viewer's thread (through a
    temporary `threading.excepthook`) and for the timeout.

    Returns:
        The viewer's handle and the threads it started, for `close` to wait for (a process
        that exits while the viewer still tears its window down can crash).
    """
    import mujoco.viewer

    before = set(threading.enumerate())
    result: dict[str, Any] = {}
    done = threading.Event()

    def hook(args: threading.ExceptHookArgs) -> None:
        result.setdefault("error", args.exc_value)
        done.set()

    def launch() -> None:
        try:
            result["handle"] = mujoco.viewer.launch_passive(
                model, data, key_callback=key, show_left_ui=ui, show_right_ui=ui
            )
        except Exception as err:  # whatever the viewer raises, one line for the user
            result.setdefault("error", err)
        done.set()

    helper = threading.Thread(target=launch, name="museum_mj-viewer-launch", daemon=True)
    previous, threading.excepthook = threading.excepthook, hook
    try:
        helper.start()
        done.wait(LAUNCH_TIMEOUT_S)
    finally:
        threading.excepthook = previous
    if "handle" not in result:
        err = result.get("error")
        reason = (
            f"{type(err).__name__}: {err}"
            if err is not None
            else f"no window within {LAUNCH_TIMEOUT_S:.0f} s"
        )
        raise ViewerUnavailable(f"the viewer did not open: {reason}".replace("\n", " "))
    threads = [t for t in threading.enumerate() if t not in before and t is not helper]
    return result["handle"], threads
