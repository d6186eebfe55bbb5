"""Workspace bounds, the top-down pixel grid, and the pixel/angle conventions of every action.

Defined once here (the benchmark repeats them in three places and they drift apart).

Frames and units
----------------
World frame: metres, z up, the robot base at the origin, the workspace in front of it along +x.
Top-down grid: an (H, W) = (320, 160) array at 3.125 mm per cell. **Row index u runs along world y,
column index v along world x**, both increasing::

    x = x_min + (v + 0.5) * pixel_size        v = floor((x - x_min) / pixel_size)
    y = y_min + (u + 0.5) * pixel_size        u = floor((y - y_min) / pixel_size)

Cell centres (+0.5) make the two directions exact inverses; the benchmark mixes floor, round and
no offset, which disagree by up to half a pixel (1.56 mm). We keep one convention instead.

Angles: rotation bin i of n means the world yaw ``theta_i = 2 pi i / n`` (counter-clockwise about
+z seen from above). Because (column, row) = (x, y) without a reflection, rotating an array by
theta means: the content at offset (dcol, drow) from a pivot moves to R(theta) @ (dcol, drow),
exactly the world-yaw rotation. There is no sign flip anywhere in gem_lite. (Every figure draws
top-down arrays with rows growing upwards, ``viz.figures.style``, so a positive yaw also looks
counter-clockwise on screen.)

Actions: a pick pose and a place pose, each (xyz, yaw) of the suction tool. The pick angle is the
tool yaw at pick; the place angle of the learned models is the *relative* yaw
``delta = yaw_place - yaw_pick``, the rotation applied to the held object.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigBase

PIXEL_SIZE = 0.003125
"""Metres per top-down cell (benchmark value, gives 320 x 160)."""

TASK_BOUNDS = np.array([[0.25, 0.75], [-0.5, 0.5], [0.0, 0.3]])
"""(3, 2) metres, rows x, y, z; columns min, max. Used for spawning, the oracle and rewards."""

AGENT_BOUNDS = np.array([[0.25, 0.75], [-0.5, 0.5], [0.0, 0.28]])
"""(3, 2) metres, what the learned models see (the benchmark caps z at 0.28 here)."""


@dataclass(frozen=True)
class Grid(ConfigBase):
    """The top-down orthographic grid: bounds (3, 2) metres and square cells of ``pixel_size``."""

    bounds: tuple = tuple(map(tuple, AGENT_BOUNDS))
    pixel_size: float = PIXEL_SIZE

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) = (rows along y, columns along x)."""
        b = np.asarray(self.bounds)
        h = int(round((b[1, 1] - b[1, 0]) / self.pixel_size))
        w = int(round((b[0, 1] - b[0, 0]) / self.pixel_size))
        return h, w

    def pix_to_xy(self, u, v):
        """Cell (row u, column v) -> world (x, y) of the cell centre. Accepts scalars or arrays."""
        b = np.asarray(self.bounds)
        x = b[0, 0] + (np.asarray(v) + 0.5) * self.pixel_size
        y = b[1, 0] + (np.asarray(u) + 0.5) * self.pixel_size
        return x, y

    def xy_to_pix(self, x, y):
        """World (x, y) -> cell (row u, column v), floor binning, clipped to the grid."""
        b = np.asarray(self.bounds)
        h, w = self.shape
        v = np.floor((np.asarray(x) - b[0, 0]) / self.pixel_size).astype(int)
        u = np.floor((np.asarray(y) - b[1, 0]) / self.pixel_size).astype(int)
        return np.clip(u, 0, h - 1), np.clip(v, 0, w - 1)

    def pix_to_xyz(self, u: int, v: int, heightmap: np.ndarray) -> np.ndarray:
        """Cell (u, v) and an (H, W) heightmap in metres above z_min -> (3,) world point."""
        x, y = self.pix_to_xy(u, v)
        z = np.asarray(self.bounds)[2, 0] + float(heightmap[u, v])
        return np.array([float(x), float(y), z])

    def contains(self, x: float, y: float) -> bool:
        b = np.asarray(self.bounds)
        return bool(b[0, 0] <= x < b[0, 1] and b[1, 0] <= y < b[1, 1])


DEFAULT_GRID = Grid()


def wrap_angle(theta):
    """Angle(s) in radians wrapped to [0, 2 pi)."""
    return np.mod(theta, 2 * np.pi)


def yaw_to_bin(yaw, n_rotations: int):
    """World yaw (rad) -> nearest rotation bin i in [0, n), where bin i is yaw 2 pi i / n.

    A number gives an int; a torch tensor (e.g. a batch's (B,) label yaws) gives a long tensor
    of the same shape, computed in the tensor's own dtype and device (training labels).
    """
    step = 2 * np.pi / n_rotations
    if hasattr(yaw, "remainder"):  # a torch tensor: the same arithmetic, without leaving torch
        return (yaw.remainder(2 * np.pi) / step).round().long() % n_rotations
    return int(np.round(wrap_angle(yaw) / step)) % n_rotations


def bin_to_yaw(i: int, n_rotations: int) -> float:
    """Rotation bin i -> world yaw 2 pi i / n in radians (no sign flip, see module docstring)."""
    return 2 * np.pi * (int(i) % n_rotations) / n_rotations


def yaw_to_quat(yaw: float) -> tuple[float, float, float, float]:
    """Pure yaw about world z -> quaternion (x, y, z, w)."""
    return (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))


def quat_to_yaw(quat_xyzw) -> float:
    """Quaternion (x, y, z, w) -> yaw about world z (rad), the rotation's heading in the xy plane."""
    x, y, z, w = quat_xyzw
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
