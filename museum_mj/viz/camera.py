"""Where MuJoCo's perspective camera draws a world point: pose, field of view, projection."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class Camera:
    """A camera's pose and image geometry, enough to project world points to pixels.

    Attributes:
        pos: (3,) position in the world, m.
        xmat: (3, 3) orientation; columns are the camera's x (right), y (up) and z (backwards:
            MuJoCo cameras look along -z) axes in world coordinates.
        fovy: vertical field of view, degrees.
        width, height: image size, pixels.
    """

    pos: np.ndarray
    xmat: np.ndarray
    fovy: float
    width: int
    height: int

    @classmethod
    def from_data(
        cls, model: mujoco.MjModel, data: mujoco.MjData, camera: int, width: int, height: int
    ) -> Camera:
        """The pose of camera `camera` (id) after `mj_forward` (or `mj_kinematics`)."""
        return cls(
            data.cam_xpos[camera].copy(),
            data.cam_xmat[camera].reshape(3, 3).copy(),
            float(model.cam_fovy[camera]),
            width,
            height,
        )


def project(camera: Camera, world_xyz: np.ndarray) -> np.ndarray:
    """Pixel coordinates of world points as MuJoCo's perspective camera draws them.

    Args:
        camera: the camera (see `Camera`, or `MuseumRenderer.camera`).
        world_xyz: (..., 3) points in the world, m.
    Returns:
        (..., 2) float (u, v): u the column from the left edge, v the row from the top edge,
        in pixels; pixel (i, j) covers u in [j, j+1) and v in [i, i+1). Points behind the
        camera give NaN.
    """
    p = np.asarray(world_xyz, dtype=float)
    local = (p - camera.pos) @ camera.xmat  # world -> camera axes
    depth = -local[..., 2]
    focal = camera.height / 2 / np.tan(np.radians(camera.fovy) / 2)  # pixels
    with np.errstate(divide="ignore", invalid="ignore"):
        u = camera.width / 2 + focal * local[..., 0] / depth
        v = camera.height / 2 - focal * local[..., 1] / depth
    uv = np.stack([u, v], axis=-1)
    return np.where((depth > 0)[..., None], uv, np.nan)
