"""Offscreen frames, MP4 writing and GL backend selection (headless; MUJOCO_GL may be unset).

Content checks place robots and targets by hand, project chosen world points with
`render.project` and compare the pixels there with the colours the renderer promises.
"""

from __future__ import annotations

import os
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest

from museum_mj import Scenario, gl
from museum_mj.lab.bench import measure_fps
from museum_mj.sim.world import TARGET_HALF_HEIGHT, compile_world
from museum_mj.viz.render import (
    OBSERVED_RGBA,
    UNOBSERVED_RGBA,
    WASTE_RGBA,
    MuseumRenderer,
    weight_grey,
)
from museum_mj.viz.video import VideoWriter, encoded_frames, side_by_side

SC = Scenario.preset("3t3r")
# Away from the text box (top left) and the legend (bottom right).
POSES = np.array([[-1.0, 0.6, 0.3], [0.7, -0.5, 2.0], [1.1, 1.2, -1.2]])
TARGETS = np.array([[-0.4, 0.1], [0.3, -0.9], [-1.2, -1.0]])
CHASSIS_TOP = 0.065  # m: chassis centre 0.045 + half height 0.02 (robot.xml)
MARKER_TOP = 0.077  # m: weight marker centre 0.071 + half height 0.006
TARGET_TOP = 2 * TARGET_HALF_HEIGHT
RING_TOP = 0.006  # m: waste mark centre 0.004 + half height 0.002 (world.py)


@pytest.fixture(scope="module")
def renderer():
    model, index = compile_world(SC)
    with MuseumRenderer(model, index, SC, width=1280, height=960) as r:
        yield r


def patch(image: np.ndarray, uv: np.ndarray, half: int = 1) -> np.ndarray:
    """Median RGB of the (2 half + 1)^2 pixels around pixel coordinates uv."""
    col, row = int(np.floor(uv[0])), int(np.floor(uv[1]))
    assert half <= col < image.shape[1] - half and half <= row < image.shape[0] - half
    block = image[row - half : row + half + 1, col - half : col + half + 1].reshape(-1, 3)
    return np.median(block, axis=0)


def looks_like(pixel: np.ndarray, rgba: tuple[float, ...], tol: float = 45.0) -> bool:
    """Same dominant channel and within `tol` (0-255 units) in RGB of the colour."""
    want = 255 * np.asarray(rgba[:3])
    return int(np.argmax(pixel)) == int(np.argmax(want)) and np.linalg.norm(pixel - want) < tol


def robot_point(pose: np.ndarray, local_xy: tuple[float, float], z: float) -> np.ndarray:
    """World point at `local_xy` (m, robot frame) on a robot at `pose`, height z (m)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    x, y = local_xy
    return np.array([pose[0] + c * x - s * y, pose[1] + s * x + c * y, z])


def ring_point(target_xy: np.ndarray) -> np.ndarray:
    """A point of the waste ring between the target's edge (0.05 m) and the ring's (0.11 m),
    on the side facing the camera axis so that the target's side does not hide it."""
    inward = -target_xy / np.linalg.norm(target_xy)
    return np.array([*(target_xy + 0.08 * inward), RING_TOP])


def test_overview_frames_the_whole_museum(renderer):
    corners = np.array([[x, y, 0.15] for x in (-2.05, 2.05) for y in (-2.05, 2.05)])
    uv = renderer.project(corners)
    assert np.all(uv >= 0) and np.all(uv[:, 0] < 1280) and np.all(uv[:, 1] < 960)
    np.testing.assert_allclose(renderer.project([0.0, 0.0, 0.0]), [640, 480], atol=1e-6)
    # x grows to the right, y upwards in the image
    u0, v0 = renderer.project([0.0, 0.0, 0.0])
    u1, v1 = renderer.project([1.0, 1.0, 0.0])
    assert u1 > u0 and v1 < v0


@pytest.mark.parametrize(("width", "height"), [(640, 480), (320, 480), (480, 480)])
def test_overview_fits_any_frame_shape(width, height):
    model, index = compile_world(SC)
    with MuseumRenderer(model, index, SC, width, height, legend=False) as r:
        corners = np.array([[x, y, 0.15] for x in (-2.05, 2.05) for y in (-2.05, 2.05)])
        uv = r.project(corners)
        assert np.all(uv >= 0) and np.all(uv[:, 0] < width) and np.all(uv[:, 1] < height)
        # the projection agrees with the picture: the wall's corner is drawn where projected
        image = r.frame(POSES, TARGETS)
        u, v = r.project([2.0, 2.0, 0.0])
        inner = patch(image, (u - 3, v + 3), half=0)  # floor, inside the corner
        outer = patch(image, (u + 6, v - 6), half=0)  # wall top, outside it
        assert inner.mean() > 150 and outer.mean() < 130, (inner, outer)


def test_each_robot_appears_in_its_colour(renderer):
    image = renderer.frame(POSES, TARGETS, weights=np.full(3, 0.5), observers=np.zeros(3))
    assert image.shape == (960, 1280, 3) and image.dtype == np.uint8
    for pose, spec in zip(POSES, SC.robots, strict=True):
        for side in (0.04, -0.04):  # on the chassis top, clear of both markers
            pixel = patch(image, renderer.project(robot_point(pose, (0.0, side), CHASSIS_TOP)))
            assert looks_like(pixel, spec.rgba), (pixel, spec.rgba)
    # and the floor between robots is not a robot colour
    floor = patch(image, renderer.project([0.0, 1.6, 0.0]))
    assert not any(looks_like(floor, spec.rgba) for spec in SC.robots)


def test_heading_marker_points_along_the_yaw(renderer):
    image = renderer.frame(POSES, TARGETS, weights=np.full(3, 0.5))
    for pose, spec in zip(POSES, SC.robots, strict=True):
        front = patch(image, renderer.project(robot_point(pose, (0.045, 0.0), 0.072)), half=0)
        back = patch(image, renderer.project(robot_point(pose, (-0.045, 0.0), CHASSIS_TOP)))
        assert front.min() > 200, front  # the white heading marker
        assert looks_like(back, spec.rgba), back


def test_sensing_disc_tints_the_floor_in_the_robot_colour(renderer):
    image = renderer.frame(POSES, TARGETS)
    for pose, spec in zip(POSES, SC.robots, strict=True):
        # 0.3 m in front (inside the 0.5 m range) vs 0.7 m in front (outside), same tile
        inside = patch(image, renderer.project(robot_point(pose, (0.3, 0.0), 0.0)), half=0)
        outside = patch(image, renderer.project(robot_point(pose, (0.7, 0.0), 0.0)), half=0)
        channel = int(np.argmax(spec.rgba[:3]))
        tint = inside / inside.sum() - outside / outside.sum()
        assert int(np.argmax(tint)) == channel, (inside, outside, spec.rgba)


def test_weight_marker_brightens_with_weight(renderer):
    image = renderer.frame(POSES, TARGETS, weights=[0.5, 1.0, 1.5])
    greys = [
        patch(image, renderer.project(robot_point(p, (-0.01, 0.0), MARKER_TOP))) for p in POSES
    ]
    for pixel, w in zip(greys, (0.5, 1.0, 1.5), strict=True):
        assert np.ptp(pixel) < 12, pixel  # grey: r = g = b
        assert abs(pixel.mean() - 255 * weight_grey(w)) < 30, (w, pixel)
    levels = [g.mean() for g in greys]
    assert levels[1] - levels[0] > 60 and levels[2] - levels[1] > 60, levels


def test_targets_change_colour_when_observed(renderer):
    image = renderer.frame(POSES, TARGETS, observers=[0, 1, 3])
    tops = [patch(image, renderer.project([*t, TARGET_TOP])) for t in TARGETS]
    assert looks_like(tops[0], UNOBSERVED_RGBA), tops[0]
    assert looks_like(tops[1], OBSERVED_RGBA), tops[1]
    assert looks_like(tops[2], OBSERVED_RGBA), tops[2]
    assert np.linalg.norm(tops[0] - tops[1]) > 100


def test_waste_ring_only_when_two_or_more_observe(renderer):
    image = renderer.frame(POSES, TARGETS, observers=[0, 1, 2])
    rings = [patch(image, renderer.project(ring_point(t))) for t in TARGETS]
    assert not looks_like(rings[0], WASTE_RGBA) and not looks_like(rings[1], WASTE_RGBA)
    assert looks_like(rings[2], WASTE_RGBA), rings[2]
    image = renderer.frame(POSES, TARGETS, observers=[2, 0, 1])
    rings = [patch(image, renderer.project(ring_point(t))) for t in TARGETS]
    assert looks_like(rings[0], WASTE_RGBA)
    assert not looks_like(rings[2], WASTE_RGBA), "the ring must go when observers drop"


def test_frames_follow_the_state(renderer):
    a = renderer.frame(POSES, TARGETS)
    assert np.array_equal(a, renderer.frame(POSES, TARGETS)), "same state, same frame"
    moved = POSES.copy()
    moved[0, :2] += [0.3, -0.2]
    b = renderer.frame(moved, TARGETS + 0.1)
    assert (np.abs(a.astype(int) - b).max(axis=-1) > 30).sum() > 200
    spec = SC.robots[0]
    assert looks_like(
        patch(b, renderer.project(robot_point(moved[0], (0.0, 0.04), CHASSIS_TOP))), spec.rgba
    )
    assert not looks_like(
        patch(b, renderer.project(robot_point(POSES[0], (0.0, 0.04), CHASSIS_TOP))), spec.rgba
    )


def test_overlay_text_is_drawn(renderer):
    plain = renderer.frame(POSES, TARGETS)
    text = renderer.frame(POSES, TARGETS, lines=["t = 12.3 s", "mode learning"])
    changed = np.abs(plain.astype(int) - text).max(axis=-1) > 0
    rows, cols = np.nonzero(changed)
    assert changed.sum() > 100 and rows.max() < 150 and cols.max() < 400
    assert (text[rows, cols] == 255).all(axis=-1).any(), "white text"


def test_renderer_leaves_the_given_model_alone():
    model, index = compile_world(SC)
    rgba, size = model.geom_rgba.copy(), model.geom_size.copy()
    with MuseumRenderer(model, index, SC, 320, 240) as r:
        r.frame(POSES, TARGETS, weights=[0.5, 1.5, 1.0], observers=[2, 2, 2])
    assert np.array_equal(model.geom_rgba, rgba) and np.array_equal(model.geom_size, size)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"width": 2560, "height": 480}, "offscreen buffer 1920x1080"),
        ({"width": 640, "height": 1200}, "offscreen buffer"),
        ({"width": 0, "height": 480}, "width"),
        ({"quality": "ultra"}, "quality"),
        ({"camera": "nowhere"}, "overview"),
    ],
)
def test_bad_settings_are_rejected(kwargs, match):
    model, index = compile_world(SC)
    with pytest.raises(ValueError, match=match):
        MuseumRenderer(model, index, SC, **kwargs)


def test_frame_rejects_bad_inputs(renderer):
    with pytest.raises(ValueError, match="robot_poses"):
        renderer.frame(POSES[:2], TARGETS)
    with pytest.raises(ValueError, match="weights"):
        renderer.frame(POSES, TARGETS, weights=[1.0, 0.0, 1.0])


def test_high_quality_renders():
    model, index = compile_world(SC)
    with MuseumRenderer(model, index, SC, 320, 240, quality="high") as r:
        image = r.frame(POSES, TARGETS)
    assert image.shape == (240, 320, 3) and image.std() > 10


def test_mp4_round_trip(tmp_path):
    model, index = compile_world(SC)
    path = tmp_path / "clip.mp4"
    frames = []
    with MuseumRenderer(model, index, SC, 640, 480) as r, VideoWriter(path, fps=30) as video:
        for k in range(20):
            frames.append(r.frame(POSES, TARGETS + 0.02 * k, lines=[f"frame {k}"]))
            video.append(frames[-1])
        assert not path.exists(), "the final name appears only once the file is complete"
    assert path.exists() and list(tmp_path.iterdir()) == [path], "no temporary file left"
    assert encoded_frames(path) == 20
    decoded = iio.imread(path, plugin="FFMPEG", index=None)
    assert decoded.shape == (20, 480, 640, 3)
    assert np.abs(decoded[10].astype(int) - frames[10]).mean() < 4


def test_video_size_is_never_rescaled(tmp_path):
    path = tmp_path / "odd_blocks.mp4"
    with VideoWriter(path) as video:
        for k in range(3):
            video.append(np.full((50, 100, 3), 40 * k, dtype=np.uint8))
    assert iio.imread(path, plugin="FFMPEG", index=None).shape == (3, 50, 100, 3)
    with pytest.raises(ValueError, match="even"), VideoWriter(tmp_path / "odd.mp4") as video:
        video.append(np.zeros((51, 100, 3), dtype=np.uint8))


def test_video_writer_leaves_no_file_on_error(tmp_path):
    path = tmp_path / "broken.mp4"
    with pytest.raises(RuntimeError, match="boom"), VideoWriter(path) as video:
        for _ in range(5):
            video.append(np.zeros((480, 640, 3), dtype=np.uint8))
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_video_writer_refuses_a_directory_and_keeps_an_old_file_on_error(tmp_path):
    with pytest.raises(ValueError, match="directory"):
        VideoWriter(tmp_path)
    old = tmp_path / "old.mp4"
    old.write_bytes(b"the previous video")
    with pytest.raises(RuntimeError, match="boom"), VideoWriter(old) as video:
        video.append(np.zeros((48, 64, 3), dtype=np.uint8))
        raise RuntimeError("boom")
    assert old.read_bytes() == b"the previous video" and list(tmp_path.iterdir()) == [old]


def test_a_video_the_encoder_did_not_finish_is_an_error(tmp_path, monkeypatch):
    # imageio does not check ffmpeg's exit status; VideoWriter counts the frames in the file
    from museum_mj.viz import video as video_module

    monkeypatch.setattr(video_module, "encoded_frames", lambda path: 1)
    path = tmp_path / "short.mp4"
    with pytest.raises(OSError, match="1 of 3 frames"), VideoWriter(path) as video:
        for _ in range(3):
            video.append(np.zeros((48, 64, 3), dtype=np.uint8))
    assert list(tmp_path.iterdir()) == []
    broken = tmp_path / "broken.mp4"
    broken.write_bytes(b"\x00\x00\x00\x18ftypisom")
    assert encoded_frames(broken) == 0


def test_video_writer_rejects_mixed_sizes_and_empty_videos(tmp_path):
    with pytest.raises(ValueError, match="differs"), VideoWriter(tmp_path / "a.mp4") as video:
        video.append(np.zeros((480, 640, 3), dtype=np.uint8))
        video.append(np.zeros((240, 320, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match="no frames"), VideoWriter(tmp_path / "b.mp4"):
        pass
    assert list(tmp_path.iterdir()) == []


def test_side_by_side():
    left = np.zeros((480, 640, 3), dtype=np.uint8)
    right = np.full((480, 640, 3), 100, dtype=np.uint8)
    both = side_by_side(left, right)
    assert both.shape == (480, 1280, 3)
    assert (both[:, 638:642] == 255).all()
    assert (both[:, :638] == 0).all() and (both[:, 642:] == 100).all()
    with pytest.raises(ValueError, match="heights"):
        side_by_side(left, right[:240])


def test_measure_fps_reports_every_stage():
    result = measure_fps(SC, n_frames=10, width=320, height=240)
    assert result["frames"] == 10 and result["gl"] in ("egl", "osmesa")
    for key in ("fps", "step_fps", "render_fps", "encode_fps"):
        assert result[key] > 0


def test_select_backend_is_cached():
    first = gl.select_backend()
    assert first in ("egl", "osmesa") and gl.select_backend() == first
    assert os.environ["MUJOCO_GL"] == first


def _select_in_child(
    mujoco_gl: str, drop: tuple[str, ...] = ()
) -> subprocess.CompletedProcess[str]:
    """`gl.select_backend()` in a fresh process with MUJOCO_GL set as the user would."""
    env = {
        k: v for k, v in os.environ.items() if not k.startswith("_MUSEUM_MJ_GL") and k not in drop
    }
    env["MUJOCO_GL"] = mujoco_gl
    code = (
        "import sys\n"
        "from museum_mj import gl\n"
        "try:\n"
        "    print(gl.select_backend())\n"
        "except gl.RenderUnavailable as err:\n"
        "    print(err)\n"
        "    sys.exit(3)\n"
    )
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )


def test_no_usable_backend_is_one_line_naming_the_packages():
    run = _select_in_child("nonsense")
    assert run.returncode == 3, run.stderr
    assert "Traceback" not in run.stderr
    message = run.stdout.strip()
    assert "\n" not in message
    assert "libegl1 libegl-mesa0 libgl1-mesa-dri" in message and "libosmesa6" in message
    assert "MUJOCO_GL=nonsense" in message


def test_osmesa_is_tried_when_egl_fails():
    # With no EGL vendor library, EGL cannot start: OSMesa must be tried next, and (where
    # libosmesa6 is installed) bound in the same process so that a frame renders.
    env = {k: v for k, v in os.environ.items() if not k.startswith("_MUSEUM_MJ_GL")}
    env.pop("MUJOCO_GL", None)
    env["__EGL_VENDOR_LIBRARY_FILENAMES"] = "/nonexistent/egl_vendor.json"
    code = (
        "import sys\n"
        "from museum_mj import Scenario\n"
        "from museum_mj import gl\n"
        "from museum_mj.viz.render import MuseumRenderer\n"
        "from museum_mj.sim.world import compile_world\n"
        "try:\n"
        "    backend = gl.select_backend()\n"
        "except gl.RenderUnavailable as err:\n"
        "    print(err)\n"
        "    sys.exit(3)\n"
        "sc = Scenario.preset('1t2r')\n"
        "model, index = compile_world(sc)\n"
        "image = MuseumRenderer(model, index, sc, 64, 48).frame([[0, 0, 0], [1, 1, 0]], [[1, 0]])\n"
        "print(backend, image.std() > 5)\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=180
    )
    if run.returncode == 3:  # no libosmesa6 here: both were tried, in order
        message = run.stdout.strip()
        assert message.index("MUJOCO_GL=egl") < message.index("MUJOCO_GL=osmesa"), message
        assert "libosmesa6" in message
    else:
        assert run.returncode == 0, run.stderr
        assert run.stdout.strip() == "osmesa True"


def test_backend_is_bound_even_if_mujoco_was_imported_first():
    # Importing mujoco with MUJOCO_GL unset binds GLFW; rendering must still switch to EGL.
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("_MUSEUM_MJ_GL") and k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")
    }
    code = (
        "import mujoco\n"
        "from museum_mj import Scenario\n"
        "from museum_mj.viz.render import MuseumRenderer\n"
        "from museum_mj.sim.world import compile_world\n"
        "sc = Scenario.preset('1t2r')\n"
        "model, index = compile_world(sc)\n"
        "r = MuseumRenderer(model, index, sc, 64, 48)\n"
        "image = r.frame([[0, 0, 0], [1, 1, 0]], [[-1, -1]])\n"
        "print(r.model.vis.global_.offwidth, image.shape, image.std() > 5)\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.split("\n")[0] == "1920 (48, 64, 3) True"


def test_an_explicit_request_is_honoured():
    working = gl.select_backend()
    run = _select_in_child(working)
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.strip() == working
    # a request that cannot work is reported, not replaced by another backend
    run = _select_in_child("glfw", drop=("DISPLAY",))
    assert run.returncode == 3 and "MUJOCO_GL=glfw" in run.stdout, run.stdout + run.stderr
