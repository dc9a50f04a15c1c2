"""The live viewer (`python -m museum_mj.run --viewer`, `museum_mj.viz.live`).

Without a display, `--viewer` is refused in one line with exit code 2 before anything is
simulated (the spy policy below leaves a file `simulated` at the first step of an episode).
Under a virtual X server (Xvfb, Debian package xvfb, which .ci/run installs) the viewer runs
short episodes on both backends without changing their results, keeps to the requested pace,
shows the robots in their colours, and stops the episode when its window is closed. The text
panels lie outside the museum's picture at any window size (MuJoCo's overlay layout against
the walls as MuJoCo's camera projects them), and at every sync the panel and the robots'
labels show the same weights. Every viewer is a subprocess: GLFW and the viewer's threads
stay out of the test process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np
import pytest
from handmade import SPY
from xserver import no_display_env, virtual_display

from museum_mj import Scenario
from museum_mj.sim.world import compile_world
from museum_mj.viz import live
from museum_mj.viz import viewer_layout as layout


@pytest.fixture
def scratch(tmp_path: Path) -> Path:
    (tmp_path / "spy_policy.py").write_text(SPY)
    return tmp_path


def run(
    *args: str, cwd: Path, env: dict[str, str], timeout: float = 120
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "museum_mj.run", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def assert_refused(res: subprocess.CompletedProcess[str], folder: Path) -> str:
    """Exit 2, one line on stderr, no traceback, nothing simulated: the line."""
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("museum_mj.run: error: "), res.stderr
    assert res.stdout == ""
    assert not (folder / "simulated").exists(), "refused only after simulating"
    return lines[0]


NO_DISPLAY = {
    "unset": (None, "--viewer: no display (DISPLAY is unset)"),
    "unreachable": (":9173", "--viewer: cannot open a window on display :9173: GLFW"),
}


@pytest.mark.parametrize("case", NO_DISPLAY)
def test_no_display_is_one_line_and_exit_2_before_simulating(scratch, case):
    display, message = NO_DISPLAY[case]
    child_env = no_display_env()
    if display is not None:
        child_env["DISPLAY"] = display
    res = run(
        "--viewer",
        *("--mode", "spy_policy:Spy", "--backend", "kinematic", "--steps", "50"),
        cwd=scratch,
        env=child_env,
    )
    assert message in assert_refused(res, scratch)
    assert not (scratch / "out").exists() or not any((scratch / "out").iterdir())


BAD_OPTIONS = {
    "speed_without_viewer": (["--viewer-speed", "2"], "--viewer-speed: needs --viewer"),
    "speed_zero": (["--viewer", "--viewer-speed", "0"], "--viewer-speed: must be a positive"),
    "speed_negative": (["--viewer", "--viewer-speed", "-1"], "must be a positive number"),
    "speed_nan": (["--viewer", "--viewer-speed", "nan"], "must be a positive number"),
    "speed_not_a_number": (["--viewer", "--viewer-speed", "x"], "invalid float value"),
    "with_video": (["--viewer", "--video"], "--viewer: not with --video"),
}


@pytest.mark.parametrize("case", BAD_OPTIONS)
def test_bad_viewer_options_are_refused_before_simulating(scratch, case):
    args, message = BAD_OPTIONS[case]
    res = run(
        *args,
        *("--mode", "spy_policy:Spy", "--backend", "kinematic", "--steps", "50"),
        cwd=scratch,
        env=no_display_env(),
    )
    assert message in assert_refused(res, scratch)


@pytest.fixture(scope="module")
def xvfb() -> Iterator[dict[str, str]]:
    """A virtual X server for this module's tests; yields the environment that uses it."""
    with virtual_display() as env:
        yield env


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_viewer_runs_an_episode_and_changes_nothing(tmp_path, xvfb, backend):
    common = ("--mode", "learning", "--backend", backend, "--steps", "50", "--seed", "2")
    shown = run(
        "--viewer",
        "--viewer-speed",
        "1000",
        *common,
        "--json",
        "--out",
        "v",
        cwd=tmp_path,
        env=xvfb,
    )
    assert shown.returncode == 0, shown.stderr
    assert "Traceback" not in shown.stderr
    plain = run(*common, "--json", "--out", "p", cwd=tmp_path, env=xvfb)
    assert plain.returncode == 0, plain.stderr
    assert json.loads(shown.stdout.splitlines()[-1]) == json.loads(plain.stdout.splitlines()[-1])
    assert (tmp_path / "v" / "results.jsonl").exists()


API = """
import json, os, sys, time

import numpy as np
from PIL import ImageGrab

from museum_mj import Scenario
from museum_mj.episode import run_episode
from museum_mj.viz.live import LiveViewer, ViewerClosed

sc = Scenario.preset("3t3r")
out = {}
with LiveViewer(sc, mode="apf", backend="kinematic", speed=8.0) as viewer:
    start = time.monotonic()
    run_episode(sc, "apf", "kinematic", seed=1, steps=100, on_step=viewer)
    out["wall_s"] = time.monotonic() - start
    out["museum_s"] = 100 * sc.control_dt
    out["achieved"] = viewer.achieved_speed
    time.sleep(0.5)  # a few frames of the last state
    screen = np.asarray(ImageGrab.grab(xdisplay=os.environ["DISPLAY"]).convert("RGB"), dtype=float)
    out["robot_pixels"] = [
        int((np.abs(screen - 255 * np.array(r.rgba[:3])).max(axis=-1) < 40).sum())
        for r in sc.robots
    ]

    out["layout"] = viewer.layout()

# at every sync: the weights in the status panel and in the robots' labels
learner = Scenario.preset("1t2r")
with LiveViewer(learner, mode="learning", backend="kinematic", speed=1000.0) as viewer:
    handle, shown = viewer.handle, {}
    set_texts, sync = handle.set_texts, handle.sync
    pairs = []

    def record_texts(texts):
        shown["values"] = texts[0][3].splitlines()
        set_texts(texts)

    def record_sync(*args):
        scn = handle.user_scn
        labels = [str(scn.geoms[i].label).split(" w ")[1] for i in range(scn.ngeom)]
        pairs.append([shown["values"][4 : 4 + learner.n_robots], labels])
        sync(*args)

    handle.set_texts, handle.sync = record_texts, record_sync
    run_episode(learner, "learning", "kinematic", seed=3, steps=800, on_step=viewer)
    time.sleep(0.2)
    out["pairs"] = pairs

with LiveViewer(sc, mode="apf", backend="kinematic", speed=1000.0) as viewer:
    def on_step(view):
        if view.step == 20:
            viewer.handle.close()
        viewer(view)
    try:
        run_episode(sc, "apf", "kinematic", seed=1, steps=200, on_step=on_step)
    except ViewerClosed:
        out["closed"] = True
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def api_run(xvfb, tmp_path_factory) -> dict[str, object]:
    res = subprocess.run(
        [sys.executable, "-c", API],
        cwd=tmp_path_factory.mktemp("api"),
        env=xvfb,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.splitlines()[-1])


def test_viewer_keeps_to_the_requested_pace(api_run):
    # 3.2 s of museum at 8x real time: never faster than 0.4 s of wall clock
    assert api_run["wall_s"] >= api_run["museum_s"] / 8.0 * 0.95
    assert api_run["achieved"] <= 8.0 * 1.05


def test_viewer_shows_each_robot_in_its_colour(api_run):
    assert all(n >= 20 for n in api_run["robot_pixels"]), api_run["robot_pixels"]


def test_viewer_panels_lie_outside_the_museum(api_run):
    shown = api_run["layout"]
    width, height = shown["viewport"]
    left, top, right, bottom = shown["arena"]
    assert left >= 0 and right <= width and top >= 0 and bottom <= height, shown
    assert len(shown["panels"]) == 2  # the status and the colour key
    for panel in shown["panels"]:
        assert not layout.overlaps(panel, shown["arena"]), shown


def test_panel_and_labels_show_the_same_step(api_run):
    pairs = api_run["pairs"]
    assert pairs and all(panel == labels for panel, labels in pairs), [
        p for p in pairs if p[0] != p[1]
    ][:3]
    assert len({tuple(panel) for panel, _ in pairs}) > 1, "no weight changed while shown"


def test_closing_the_window_stops_the_episode(api_run):
    assert api_run.get("closed") is True


def test_closing_the_window_on_the_command_line_is_exit_130(tmp_path, xvfb):
    code = (
        "import sys\n"
        "from museum_mj import run\n"
        "from museum_mj.viz import live\n"
        "call = live.LiveViewer.__call__\n"
        "def closing(self, view):\n"
        "    if view.step == 10:\n"
        "        self.handle.close()\n"
        "    call(self, view)\n"
        "live.LiveViewer.__call__ = closing\n"
        "sys.exit(run.main(['--viewer', '--viewer-speed', '1000', '--backend', 'kinematic',\n"
        "                   '--steps', '500', '--out', 'o']))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=xvfb, capture_output=True, text=True
    )
    assert res.returncode == 130, res.stderr
    assert res.stderr.splitlines()[-1] == "museum_mj.run: interrupted"
    assert not (tmp_path / "o" / "results.jsonl").exists()


# The framing itself, for window sizes the test display does not open: MuJoCo's font as the
# display check measures it, MuJoCo's camera as mjv_updateScene places it.


@pytest.fixture(scope="module")
def font(xvfb) -> layout.FontMetrics:
    before = os.environ.get("DISPLAY")
    os.environ["DISPLAY"] = xvfb["DISPLAY"]
    try:
        measured = live.check_display()
    finally:
        if before is None:
            del os.environ["DISPLAY"]
        else:
            os.environ["DISPLAY"] = before
    assert measured != live.FALLBACK_FONT, "the display check did not measure the font"
    return measured


def home_camera(sc: Scenario, name: str) -> tuple[mujoco.MjModel, layout.FreeCamera]:
    model, _ = compile_world(sc)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    pose = data.cam_xmat[cam].reshape(3, 3)
    return model, layout.FreeCamera.from_pose(data.cam_xpos[cam], pose)


@pytest.mark.parametrize("name", ["overview", "perspective"])
def test_free_camera_pose_is_where_mujoco_puts_it(name):
    model, home = home_camera(Scenario.preset("1t2r"), name)
    data = mujoco.MjData(model)
    scene = mujoco.MjvScene(model, maxgeom=1000)
    for cam in (home, layout.FreeCamera((0.4, -0.3, 0.1), 7.0, 30.0, -61.0)):
        mjv = mujoco.MjvCamera()
        cam.to_mjv(mjv)
        mujoco.mjv_updateScene(
            model, data, mujoco.MjvOption(), None, mjv, mujoco.mjtCatBit.mjCAT_ALL, scene
        )
        eyes = scene.camera
        pose = cam.pose(45.0, 640, 480)
        np.testing.assert_allclose(pose.pos, (eyes[0].pos + eyes[1].pos) / 2, atol=1e-6)
        np.testing.assert_allclose(-pose.xmat[:, 2], eyes[0].forward, atol=1e-6)
        np.testing.assert_allclose(pose.xmat[:, 1], eyes[0].up, atol=1e-6)


SIZES = [(853, 682), (1280, 720), (640, 480), (600, 900), (1920, 1080), (1100, 420)]


@pytest.mark.parametrize("name", ["overview", "perspective"])
@pytest.mark.parametrize("preset", ["1t2r", "3t3r"])
def test_framing_keeps_the_panels_off_the_museum_at_any_window_size(font, name, preset):
    sc = Scenario.preset(preset)
    model, home = home_camera(sc, name)
    fovy = float(model.vis.global_.fovy)
    corners = layout.arena_corners(sc.museum.half)
    texts = live.framed_texts(sc, "learning", "mujoco", 1000.0)
    for width, height in SIZES:
        cam = layout.frame(home, fovy, width, height, texts, font, corners)
        arena = layout.arena_rect(cam.pose(fovy, width, height), corners)
        panels = layout.overlay_rects(texts, width, height, font)
        assert arena[0] >= 0 and arena[2] <= width and arena[1] >= 0 and arena[3] <= height
        assert not any(layout.overlaps(p, arena) for p in panels), (width, height, panels, arena)
        area = layout.free_area(panels, width, height)
        fill = max(
            (arena[2] - arena[0]) / (area[2] - area[0]), (arena[3] - arena[1]) / (area[3] - area[1])
        )
        assert fill > 0.98, (width, height, fill)  # as large as the free area allows
