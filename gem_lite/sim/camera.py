"""Rendering the benchmark cameras with pybullet's CPU TinyRenderer (DIRECT mode, no GPU)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pybullet as p

from ..errors import InputError
from ..perception.cameras import CameraConfig
from ..perception.geometry import Grid
from ..perception.observation import CameraView


def render(client: int, camera: CameraConfig, rng: np.random.Generator | None = None) -> CameraView:
    """Render one view: RGB (H, W, 3) uint8, metric depth (H, W) float32, body-id segmentation.

    Noise (when ``camera.noise``): colour + N(0, 3) and depth + N(0, 3 mm), drawn from ``rng``.
    """
    h, w = camera.image_size
    R = camera.rotation
    eye = np.asarray(camera.position)
    view = p.computeViewMatrix(eye, eye + R[:, 2], -R[:, 1])  # looks along +z, image up is -y
    near, far = camera.zrange
    fov = np.degrees(2 * np.arctan((h / 2) / camera.fy))
    proj = p.computeProjectionMatrixFOV(fov, w / h, near, far)
    _, _, rgba, zbuffer, seg = p.getCameraImage(w, h, view, proj, shadow=1, renderer=p.ER_TINY_RENDERER,
                                                physicsClientId=client)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3]
    zbuffer = np.asarray(zbuffer, dtype=np.float64).reshape(h, w)
    depth = (far * near / (far - (far - near) * zbuffer)).astype(np.float32)  # linearise the z-buffer
    if camera.noise:
        if rng is None:
            raise InputError(f"camera {camera.name!r} has noise on but no random generator was given")
        rgb = np.clip(rgb + rng.normal(0, 3, rgb.shape).round(), 0, 255).astype(np.uint8)
        depth = (depth + rng.normal(0, 0.003, depth.shape)).astype(np.float32)
    seg = np.asarray(seg, dtype=np.int32).reshape(h, w)
    return CameraView(realised(camera), rgb, depth, seg)


def realised(camera: CameraConfig) -> CameraConfig:
    """The camera as pybullet's TinyRenderer really images it.

    Its pixel (row r, column c) is the ray through (c, r + 1) of the pinhole model with the
    principal point at the image centre: measured on a flat table, a row offset of exactly 1 px
    makes every view's back-projected table flat (to 0.004 mm) at 240 x 320 and 480 x 640, and a
    column offset of 0 puts a block's top-face centroid on its true position (to 0.2 mm). Without
    this, heights come out 2.7 mm (240 x 320) too high. So views carry cy - 1.
    """
    return replace(camera, cy=camera.cy - 1.0)


def oracle_camera(grid: Grid) -> CameraConfig:
    """A near-orthographic camera 1000 m above the grid centre whose pixels are exactly the grid's
    cells (one ray through each cell centre). Used only by spawning checks and the scripted oracle,
    as the benchmark's oracle camera."""
    b = np.asarray(grid.bounds)
    hg, wg = grid.shape
    height = 1000.0
    f = height / grid.pixel_size
    # Half a cell off the grid centre, so that every ray (see ``realised``) hits a cell centre
    # instead of a cell edge, where floor binning would split it between two cells.
    half = grid.pixel_size / 2
    centre = (float(b[0].mean()) + half, float(b[1].mean()) + half, height)
    # Rotation of pi about x: camera x = world x, camera y = world -y, looking straight down.
    return CameraConfig("oracle", (hg, wg), f, f, wg / 2, hg / 2, centre, (1.0, 0.0, 0.0, 0.0),
                        zrange=(height - 0.3 - 1.0, height + 1.0))
