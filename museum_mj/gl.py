"""Choose MuJoCo's OpenGL backend for headless rendering, once per process.

The user's MUJOCO_GL is honoured when set (museum_mj.sim.world keeps the original value in
`_MUSEUM_MJ_GL_REQUESTED`, since it imports mujoco with rendering disabled); otherwise EGL is
tried, then OSMesa. Each candidate is probed in a child process, because a backend that fails
can leave PyOpenGL half set up for a platform it cannot switch away from. The first one that
renders is then bound in this process: MUJOCO_GL is set and mujoco's GL-context module is
reloaded, which is only possible while no GL context exists here. The verdict is cached, and
handed to child processes through `_MUSEUM_MJ_GL_SELECTED` so that workers do not probe again.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import subprocess
import sys
from collections.abc import Iterator

REQUESTED_ENV = "_MUSEUM_MJ_GL_REQUESTED"
SELECTED_ENV = "_MUSEUM_MJ_GL_SELECTED"
AUTO_ORDER = ("egl", "osmesa")
PROBE_TIMEOUT = 30.0  # s; a first EGL start on llvmpipe takes about 1 s

# What each backend needs on Debian; named in the error message.
PACKAGES = {"egl": "libegl1 libegl-mesa0 libgl1-mesa-dri", "osmesa": "libosmesa6"}
# The PyOpenGL platform each backend loads (GLFW and GLX do not fix one through mujoco).
_PYOPENGL_PLATFORM = {"egl": "egl", "osmesa": "osmesa"}
# mujoco's spellings of "GLFW" and of "no rendering" (mujoco/rendering/classic/gl_context.py).
_GLFW_ALIASES = ("glfw", "enable", "enabled", "on", "true", "1")
_DISABLED = ("disable", "disabled", "off", "false", "0")
_KNOWN = ("egl", "osmesa", "glfw", "glx")

# A 16x16 render of one lit sphere: enough to need a working context and framebuffer.
_PROBE = """
import mujoco
model = mujoco.MjModel.from_xml_string(
    '<mujoco><worldbody><light pos="0 0 3"/><geom size="1"/></worldbody></mujoco>')
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
renderer = mujoco.Renderer(model, 16, 16)
renderer.update_scene(data)
assert renderer.render().shape == (16, 16, 3)
renderer.close()
"""

_selected: str | None = None


@contextlib.contextmanager
def rendering_disabled() -> Iterator[None]:
    """Import mujoco and dm_control inside this block: with rendering disabled, and the user's
    MUJOCO_GL kept for `select_backend`.

    Both bind a GL backend on import (an unset MUJOCO_GL makes dm_control try GLFW, which warns
    without a display; an invalid value makes both raise), and PyOpenGL cannot switch platform
    once loaded; the backend is bound on the first render instead.
    """
    os.environ.setdefault(REQUESTED_ENV, os.environ.get("MUJOCO_GL", ""))
    before = os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ["MUJOCO_GL"] = "disable"
    try:
        yield
    finally:
        os.environ["MUJOCO_GL"] = before


class RenderUnavailable(RuntimeError):
    """No usable OpenGL backend; the message is one line naming the packages to install."""


def requested_backend() -> str:
    """The user's MUJOCO_GL, lower-cased; empty when it was unset."""
    return os.environ.get(REQUESTED_ENV, os.environ.get("MUJOCO_GL", "")).strip().lower()


def select_backend() -> str:
    """Pick and bind the GL backend for this process; cached after the first call.

    Returns:
        The backend name, "egl" or "osmesa" (or "glfw"/"glx" when the user asked for it).
    Raises:
        RenderUnavailable: one line saying what was tried and which Debian packages to install.
    """
    global _selected
    if _selected is not None:
        return _selected
    requested = requested_backend()
    if requested in _DISABLED:
        raise RenderUnavailable(
            f"rendering is disabled by MUJOCO_GL={requested}; unset it or "
            f"set MUJOCO_GL=egl ({PACKAGES['egl']}) or osmesa "
            f"({PACKAGES['osmesa']})"
        )
    if requested in _GLFW_ALIASES:
        requested = "glfw"
    candidates = (requested,) if requested else AUTO_ORDER
    failures: list[str] = []
    for backend in candidates:
        reason = _check(backend)
        if reason is None:
            _bind(backend)
            _selected = backend
            os.environ[SELECTED_ENV] = backend
            return backend
        failures.append(f"MUJOCO_GL={backend}: {reason}")
    raise RenderUnavailable(_unavailable("; ".join(failures)))


def _unavailable(tried: str) -> str:
    return (
        f"no usable OpenGL backend for headless rendering (tried {tried}); install the "
        f"Debian packages {PACKAGES['egl']} (EGL) or {PACKAGES['osmesa']} (OSMesa), then "
        f"leave MUJOCO_GL unset or set it to egl or osmesa"
    )


def _check(backend: str) -> str | None:
    """Why `backend` cannot render (one line), or None if it can."""
    if backend not in _KNOWN:
        return "not a backend MuJoCo knows (egl, osmesa, glfw, glx)"
    if backend in ("glfw", "glx") and not os.environ.get("DISPLAY"):
        return "needs a display (DISPLAY is unset)"
    if os.environ.get(SELECTED_ENV) == backend == os.environ.get("MUJOCO_GL"):
        return None  # the parent process probed it
    return _probe(backend)


def _probe(backend: str) -> str | None:
    env = dict(os.environ, MUJOCO_GL=backend)
    # The child must load the platform the candidate needs, not one this process inherited.
    env.pop("PYOPENGL_PLATFORM", None)
    if backend in _PYOPENGL_PLATFORM:
        env["PYOPENGL_PLATFORM"] = _PYOPENGL_PLATFORM[backend]
    try:
        run = subprocess.run(
            [sys.executable, "-c", _PROBE],
            env=env,
            capture_output=True,
            text=True,
            timeout=PROBE_TIMEOUT,
        )
    except subprocess.TimeoutExpired:
        return f"no frame within {PROBE_TIMEOUT:.0f} s"
    if run.returncode == 0:
        return None
    lines = [line.strip() for line in run.stderr.splitlines() if line.strip()]
    last = lines[-1] if lines else f"exit status {run.returncode}"
    return last[:160]


def _bind(backend: str) -> None:
    """Make mujoco.Renderer use `backend` in this process (reload mujoco's GL-context module)."""
    import mujoco

    gl_context = sys.modules[mujoco.Renderer.__module__].gl_context
    if getattr(gl_context, "_MUJOCO_GL", None) == backend and hasattr(gl_context, "GLContext"):
        return
    platform = _PYOPENGL_PLATFORM.get(backend)
    loaded = os.environ.get("PYOPENGL_PLATFORM")
    if platform and "OpenGL.platform" in sys.modules and loaded not in (None, platform):
        raise RenderUnavailable(
            f"MUJOCO_GL={backend} works, but PyOpenGL is already set up for {loaded} in this "
            f"process; start Python with MUJOCO_GL={backend} PYOPENGL_PLATFORM={platform}"
        )
    os.environ["MUJOCO_GL"] = backend
    if platform:
        os.environ["PYOPENGL_PLATFORM"] = platform
    importlib.reload(gl_context)
    mujoco.GLContext = gl_context.GLContext
