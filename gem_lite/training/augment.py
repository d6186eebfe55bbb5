"""Random SE(2) augmentation of a whole top-down sample, labels and relevancy maps included.

A transform g = (theta, t) acts on grid positions p = (column, row) = (x, y) as
``g p = pivot + R(theta) (p - pivot) + t`` with the pivot at the grid centre: exactly the world
yaw rotation of ``gem_lite.perception.geometry`` (no sign flip). Images are resampled with
``grid_sample`` (bilinear for colour, height and relevancy; nearest for integer maps), the pick and
place pixels move with g, the pick yaw turns by theta, and the place angle (the relative yaw
delta) is unchanged: rotating the whole scene rotates pick and place alike.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from ..perception.geometry import wrap_angle


@dataclass(frozen=True)
class SE2:
    """theta: rad (world yaw). shift: (dx, dy) in cells (columns, rows)."""

    theta: float
    shift: tuple[float, float]

    def apply(self, cols, rows, shape: tuple[int, int]):
        """Move grid positions (columns, rows), arrays or scalars, by this transform."""
        h, w = shape
        cx, cy = (w - 1) / 2, (h - 1) / 2
        c, s = np.cos(self.theta), np.sin(self.theta)
        dx, dy = np.asarray(cols, float) - cx, np.asarray(rows, float) - cy
        return cx + c * dx - s * dy + self.shift[0], cy + s * dx + c * dy + self.shift[1]


def random_se2(rng: np.random.Generator, max_shift: float = 20.0, max_angle: float = np.pi) -> SE2:
    """theta uniform in [-max_angle, max_angle], shift uniform in +-max_shift cells."""
    return SE2(float(rng.uniform(-max_angle, max_angle)), tuple(rng.uniform(-max_shift, max_shift, 2)))


def warp(images: torch.Tensor, g: SE2, mode: str = "bilinear") -> torch.Tensor:
    """Resample (B, C, H, W) maps so that content at p moves to g p (zeros flow in at the borders).

    Each output cell q samples the input at g^-1 q, written out in cell units and then normalised
    for ``grid_sample`` (align_corners=False: cell centres at (2 i + 1) / size - 1).
    """
    b, _, h, w = images.shape
    rows, cols = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64),
                                indexing="ij")
    inverse = SE2(-g.theta, (0.0, 0.0))
    src_c, src_r = inverse.apply(cols.numpy() - g.shift[0], rows.numpy() - g.shift[1], (h, w))
    grid = torch.stack([torch.from_numpy((2 * src_c + 1) / w - 1), torch.from_numpy((2 * src_r + 1) / h - 1)], -1)
    grid = grid.to(images.dtype)[None].expand(b, h, w, 2)
    return F.grid_sample(images, grid, mode=mode, padding_mode="zeros", align_corners=False)


@dataclass
class TopDownSample:
    """One training example on the top-down grid.

    | Symbol | Shape | Description |
    |---|---|---|
    | rgbd | (4, H, W) float32 | RGB in [0, 1], height in metres |
    | relevancy | (2, H, W) float32 | pick and place relevancy in [0, 1] |
    | pick_uv, place_uv | (2,) float | (row, column) of the pick / place cell |
    | pick_yaw | float | tool yaw at pick (rad) |
    | place_delta | float | yaw_place - yaw_pick (rad) |
    | segmentation | (H, W) int64 or None | body ids (tests and diagnostics only) |
    | pick_symmetry | float | picked object's shape symmetry (rad, 0 round, 2 pi none): the pick label's equivalent yaws |
    | dense | (D, H/f, W/f) float32 or None | dense CLIP patch features, the CLIPort-style input |
    """

    rgbd: torch.Tensor
    relevancy: torch.Tensor
    pick_uv: np.ndarray
    place_uv: np.ndarray
    pick_yaw: float
    place_delta: float
    segmentation: torch.Tensor | None = None
    dense: torch.Tensor | None = None
    pick_symmetry: float = 2 * np.pi


def augment(sample: TopDownSample, g: SE2) -> TopDownSample:
    """``sample`` moved by g, everything transformed consistently (see module docstring)."""
    shape = tuple(sample.rgbd.shape[-2:])
    maps = warp(torch.cat([sample.rgbd, sample.relevancy])[None], g)[0]

    def move(uv):
        col, row = g.apply(uv[1], uv[0], shape)
        return np.array([row, col])

    seg = None
    if sample.segmentation is not None:  # nearest keeps ids intact; -1 (empty) is shifted to stay -1
        seg = warp((sample.segmentation[None, None] + 1).double(), g, mode="nearest")[0, 0].long() - 1
    dense = None
    if sample.dense is not None:  # a coarser grid with the same centre: only the shift scales
        f = shape[0] / sample.dense.shape[-2]
        dense = warp(sample.dense[None], SE2(g.theta, (g.shift[0] / f, g.shift[1] / f)))[0]
    return TopDownSample(maps[:4], maps[4:], move(sample.pick_uv), move(sample.place_uv),
                         float(wrap_angle(sample.pick_yaw + g.theta)), sample.place_delta, seg, dense,
                         sample.pick_symmetry)
