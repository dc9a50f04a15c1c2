"""Can a viewer window open here, and in which font will MuJoCo's viewer write?

`check_display()` says up front, in one line, why no window can open (no display, no GLFW, no
OpenGL window); the viewer cannot report that itself, as it fails in a thread of its own while
`launch_passive` waits forever for its handle. The hidden window it opens also measures
MuJoCo's font at the scale MuJoCo's viewer picks on this display, which the live viewer needs
to keep its text panels off the museum (`museum_mj.viz.viewer_layout`).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from museum_mj.viz import viewer_layout as layout

PROBE_TIMEOUT_S = 30.0  # s for the child process that opens a hidden GLFW window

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
    window = glfw.create_window(64, 64, "probe", None, None)
    if not window:
        sys.exit("GLFW could not open an OpenGL window")
    glfw.make_context_current(window)
    # MuJoCo's simulate.cc ComputeFontScale: the viewer's font scale on this display
    (buf_w, _), (win_w, _) = glfw.get_framebuffer_size(window), glfw.get_window_size(window)
    b2w = buf_w / win_w
    monitor = glfw.get_primary_monitor()
    width_mm = glfw.get_monitor_physical_size(monitor)[0] if monitor else 0
    pixels = glfw.get_video_mode(monitor).size.width if monitor else 0
    ppi = b2w * (25.4 * pixels / width_mm if width_mm else 0)
    scale = round(b2w * 100) if buf_w > win_w else (round(ppi) if 50 < ppi < 350 else 150)
    scale = min(300, max(100, round(scale * 0.02) * 50))
    try:
        import json, mujoco
        context = mujoco.MjrContext(mujoco.MjModel.from_xml_string("<mujoco/>"), scale)
        print(json.dumps({"scale": scale, "char_widths": [int(w) for w in context.charWidth[:128]],
                          "char_height": int(context.charHeight)}))
        context.free()
    except Exception:
        pass  # the window opens; only the font is not measured (the viewer estimates it)
    glfw.terminate()
except glfw.GLFWError as err:
    sys.exit(f"GLFW: {err}")
"""
# The font when it cannot be measured (macOS, or the probe could not build a context): the
# widest character and the line height of MuJoCo's font at scale 100 (measured: 14 and 18 px)
# for every character, doubled on macOS (Retina); wider than the real text, never narrower.
FALLBACK_FONT = layout.FontMetrics((14,) * 128, 18)
_font: layout.FontMetrics | None = None  # measured by the last successful check_display


class ViewerUnavailable(RuntimeError):
    """No viewer window can open here; the message is one line saying why."""


def check_display() -> layout.FontMetrics:
    """Raise ViewerUnavailable (one line) unless a GLFW window with OpenGL can open here.

    Checks that a display is named (DISPLAY or WAYLAND_DISPLAY), then opens a hidden window in
    a child process (about 0.5 s), so that a failing GL stack cannot disturb this process.

    Returns:
        The viewer's font on this display (MuJoCo's, at the scale its viewer picks), measured
        in that window; `FALLBACK_FONT` (scaled) where it cannot be measured.
    """
    global _font
    if sys.platform == "darwin":
        import mujoco.viewer

        if mujoco.viewer._MJPYTHON is None:
            raise ViewerUnavailable("on macOS the viewer needs the mjpython launcher")
        widths = tuple(2 * w for w in FALLBACK_FONT.char_widths)
        _font = layout.FontMetrics(widths, 2 * FALLBACK_FONT.char_height)
        return _font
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
    _font = FALLBACK_FONT
    for line in probe.stdout.splitlines():
        try:
            found = json.loads(line)
            _font = layout.FontMetrics(tuple(found["char_widths"]), found["char_height"])
        except (ValueError, KeyError, TypeError):
            continue
    return _font


def measured_font() -> layout.FontMetrics:
    """The font the last `check_display` measured, checking the display now if none did."""
    return _font or check_display()
