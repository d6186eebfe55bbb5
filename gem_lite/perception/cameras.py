"""Pinhole camera models of the benchmark rig and back-projection of depth to world points.

The three agent views (front, left, right) copy the CLIPort RealSense D415 poses and intrinsics.
Images can be rendered smaller than the faithful 480 x 640: intrinsics scale with the image, so
every view keeps the same field of view and the same world footprint.

Camera frame convention (benchmark): the camera looks along its +z axis, image "up" is its -y
axis, pixel column c grows along camera +x and pixel row r along camera +y.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

FAITHFUL_SIZE = (480, 640)
"""(H, W) of the benchmark's RealSense views."""
FAST_SIZE = (240, 320)
"""(H, W) used by default: 4x fewer pixels, same field of view."""


def quat_to_matrix(quat_xyzw) -> np.ndarray:
    """Quaternion(s) (..., 4) as (x, y, z, w), normalised here -> rotation matrices (..., 3, 3)."""
    q = np.asarray(quat_xyzw, dtype=float)
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


@dataclass(frozen=True)
class CameraConfig:
    """One pinhole camera.

    image_size: (H, W) pixels. fx, fy, cx, cy: intrinsics in pixels at that size.
    position: (3,) metres, world frame. quat_xyzw: camera-to-world rotation.
    zrange: (near, far) clip planes in metres. noise: add N(0, 3) colour and N(0, 3 mm) depth noise.
    """

    name: str
    image_size: tuple[int, int]
    fx: float
    fy: float
    cx: float
    cy: float
    position: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    zrange: tuple[float, float] = (0.01, 10.0)
    noise: bool = False

    @property
    def intrinsics(self) -> np.ndarray:
        """(3, 3) K matrix in pixels."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) camera-to-world rotation R_WC."""
        return quat_to_matrix(self.quat_xyzw)

    @property
    def extrinsics(self) -> np.ndarray:
        """(4, 4) camera-to-world transform T_WC = [R_WC | p_WC]."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.position
        return T

    def resized(self, image_size: tuple[int, int]) -> "CameraConfig":
        """The same camera rendered at another (H, W); intrinsics scale with the image."""
        sy = image_size[0] / self.image_size[0]
        sx = image_size[1] / self.image_size[1]
        return replace(self, image_size=tuple(image_size), fx=self.fx * sx, fy=self.fy * sy,
                       cx=self.cx * sx, cy=self.cy * sy)


def realsense_rig(image_size: tuple[int, int] = FAST_SIZE, noise: bool = False) -> tuple[CameraConfig, ...]:
    """The benchmark's front, left and right views (fx = fy = 450 at 480 x 640), at ``image_size``."""
    poses = {  # position (m), quaternion xyzw from the benchmark's Euler XYZ angles
        "front": ((1.0, 0.0, 0.75), (0.6532815, 0.6532815, -0.2705981, -0.2705981)),
        "left": ((0.0, 0.5, 0.75), (-0.3596015, 0.8681628, -0.3159508, 0.1308711)),
        "right": ((0.0, -0.5, 0.75), (-0.8681628, 0.3596015, -0.1308711, 0.3159508)),
    }
    rig = []
    for name, (pos, quat) in poses.items():
        cam = CameraConfig(name, FAITHFUL_SIZE, 450.0, 450.0, 320.0, 240.0, pos, quat, noise=noise)
        rig.append(cam.resized(image_size))
    return tuple(rig)


def backproject(depth: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """Depth image -> world points.

    depth: (H, W) float metres along the optical axis. Returns (H, W, 3) float32 world-frame points
    (X = (c - cx) d / fx, Y = (r - cy) d / fy, Z = d in the camera frame, then T_WC).
    """
    h, w = depth.shape
    rows, cols = np.mgrid[0:h, 0:w]
    d = depth.astype(np.float64)
    p_cam = np.stack([(cols - camera.cx) * d / camera.fx, (rows - camera.cy) * d / camera.fy, d], -1)
    p_world = p_cam @ camera.rotation.T + np.asarray(camera.position)
    return p_world.astype(np.float32)
