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
  right; and each robot's weight as a label beside it (a user-scene geom's label). The
  video's Pillow text and legend patch are not drawn.
- the videos' "fast" rendering: no shadows, reflections or skybox, coarse floor and cylinder
  meshes (the viewer's Rendering panel turns the effects back on).

The window opens on the scenario's `overview` camera, with the viewer's side panels hidden
(Tab and Shift+Tab show them; the mouse moves the camera as in any MuJoCo viewer). The space
bar pauses and resumes the episode. Closing the window stops the episode: the callback raises
`ViewerClosed`, a KeyboardInterrupt, so `python -m museum_mj.run --viewer` ends as on Ctrl-C
(exit 130, nothing written).

    from museum_mj import Scenario
    from museum_mj.episode import run_episode
    from museum_mj.viz.live import LiveViewer

    sc = Scenario.preset("1t2r")
    with LiveViewer(sc, mode="learning", backend="kinematic", speed=4.0) as viewer:
        result = run_episode(sc, "learning", "kinematic", seed=0, on_step=viewer)

`check_display()` says up front, in one line, why no viewer window can open (no display, no
GLFW, no OpenGL window); the viewer cannot report that itself, as it fails in a thread of its
own while `launch_passive` waits forever for its handle.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
from typing import Any

import mujoco
import numpy as np

from museum_mj.sim.diffdrive import pose_to_free_joint
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.world import compile_world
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
PROBE_TIMEOUT_S = 30.0  # s for the child process that opens a hidden GLFW window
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

# A hidden 64x64 GLFW window with an OpenGL context: what the viewer's window needs. Prints
# one line and exits 1 when that fails.
_PROBE = """
import sys
try:
    import glfw
except Exception as err:
    sys.exit(f"cannot load GLFW (the glfw package mujoco depends on): {err}")
glfw.ERROR_REPORTING = "exception"
try:
    if not glfw.init():
        sys.exit("GLFW could not initialise")
    glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
    if not glfw.create_window(64, 64, "probe", None, None):
        sys.exit("GLFW could not open an OpenGL window")
    glfw.terminate()
except glfw.GLFWError as err:
    sys.exit(f"GLFW: {err}")
"""


class ViewerUnavailable(RuntimeError):
    """No viewer window can open here; the message is one line saying why."""


class ViewerClosed(KeyboardInterrupt):
    """The viewer window was closed before the episode ended (stops it as Ctrl-C does)."""


def check_display() -> None:
    """Raise ViewerUnavailable (one line) unless a GLFW window with OpenGL can open here.

    Checks that a display is named (DISPLAY or WAYLAND_DISPLAY), then opens a hidden window in
    a child process (about 0.2 s), so that a failing GL stack cannot disturb this process.
    """
    if sys.platform == "darwin":
        import mujoco.viewer

        if mujoco.viewer._MJPYTHON is None:
            raise ViewerUnavailable("on macOS the viewer needs the mjpython launcher")
        return
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ViewerUnavailable(
            "no display (DISPLAY is unset): run it on a desktop, over ssh -X, or under "
            "xvfb-run (Debian package xvfb)"
        )
    try:
        probe = subprocess.run(
            [sys.executable, "-c", _PROBE],
            capture_output=True,
            text=True,
            timeout=PROBE_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        raise ViewerUnavailable(
            f"no GLFW window within {PROBE_TIMEOUT_S:.0f} s on display "
            f"{os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')}"
        ) from None
    if probe.returncode != 0:
        lines = [line.strip() for line in probe.stderr.splitlines() if line.strip()]
        reason = lines[-1][:200] if lines else f"exit status {probe.returncode}"
        raise ViewerUnavailable(
            f"cannot open a window on display {os.environ.get('DISPLAY', '')}: {reason}"
        )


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
        self.handle, self._threads = _launch(self.model, self.data, self._key, ui)
        with self.handle.lock():
            self.handle.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self.handle.cam.fixedcamid = self.camera_id
            for flag in OFF_FLAGS:
                self.handle.user_scn.flags[flag] = 0
        self._texts = _TextPanel(self.handle)
        self._texts.show(self._legend())
        self.handle.sync()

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

    def close(self) -> None:
        """Close the window and wait for the viewer's threads to end."""
        self._texts.close(LAUNCH_TIMEOUT_S)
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
        with self.handle.lock():
            self.data.qpos[self._free] = pose_to_free_joint(view.robot_poses[e])
            self.data.mocap_pos[self.index.target_mocap, :2] = view.target_positions[e]
            self.data.mocap_pos[self.index.target_mocap, 2] = 0.0
            self.data.time = view.time
            self._set_weights(np.asarray(view.weights[e], dtype=float))
            self._set_observers(np.asarray(view.observers[e], dtype=int))
            self._label_robots(view.robot_poses[e], view.weights[e])
            mujoco.mj_forward(self.model, self.data)
        self._texts.show([self._status(view), *self._legend()])
        self.handle.sync()
        self._last_sync = now

    def _status(self, view: Any) -> tuple[Any, Any, str, str]:
        e = self.episode
        weights = np.asarray(view.weights[e], dtype=float)
        observers = np.asarray(view.observers[e])
        labels = ["time", "mode", "backend", "speed"]
        values = [
            f"{view.time:.1f} s",
            self.mode,
            self.backend,
            f"{self.speed:g}x (achieved {self.achieved_speed:.2f}x)",
        ]
        for r, w in enumerate(weights):
            labels.append(f"robot {r} weight")
            values.append(f"{w:.2f}")
        waste = int((observers >= 2).sum())
        labels.append("waste")
        values.append(f"{waste} target(s) seen by 2+ robots" if waste else "none")
        return (
            mujoco.mjtFontScale.mjFONTSCALE_150,
            mujoco.mjtGridPos.mjGRID_TOPLEFT,
            "\n".join(labels),
            "\n".join(values),
        )

    def _legend(self) -> list[tuple[Any, Any, str, str]]:
        key = (
            ("target", "yellow: unseen, magenta: seen"),
            ("red ring", "seen by 2+ robots (waste)"),
            ("dot", "weight: .5 small dark, 1 grey, 1.5 large white"),
            ("space", "pause / resume"),
        )
        return [
            (
                mujoco.mjtFontScale.mjFONTSCALE_100,
                mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT,
                "\n".join(k for k, _ in key),
                "\n".join(v for _, v in key),
            )
        ]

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


class _TextPanel:
    """Hands the overlay texts to `Handle.set_texts` from a thread of its own.

    set_texts waits for the viewer's next frame (30-80 ms on a CPU renderer), which the episode
    must not: `show` only leaves the latest texts here, and the thread passes on the newest
    whenever the viewer has taken the previous ones.
    """

    def __init__(self, handle: Any):
        self._handle = handle
        self._pending: list[tuple[Any, Any, str, str]] | None = None
        self._stop = False
        self._ready = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="museum_mj-viewer-texts")
        self._thread.daemon = True
        self._thread.start()

    def show(self, texts: list[tuple[Any, Any, str, str]]) -> None:
        with self._ready:
            self._pending = texts
            self._ready.notify()

    def close(self, timeout: float) -> None:
        """Stop the thread, waiting at most `timeout` s for its last set_texts."""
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
                texts, self._pending = self._pending, None
            self._handle.set_texts(texts)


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
