"""Orthographic top-down projection of point clouds and fusion of several camera views.

Per view, each grid cell keeps its highest point (a z-buffer seen from above). Across views the
height is the per-cell maximum (to cope with occlusion) and the colour the mean over the views
that see the cell. The same cell-to-point index is what multi-view relevancy fusion reuses: any
per-pixel value of a view (colour, object id, a CLIP relevancy) can be projected top-down with it.

Deviation from the benchmark: a view "sees" a cell when one of its points falls in it; the
benchmark instead skips views whose colour is pure black there, which drops truly black surfaces.
"""
from __future__ import annotations

import numpy as np

from .geometry import DEFAULT_GRID, Grid


def top_down_index(points: np.ndarray, grid: Grid = DEFAULT_GRID, fill: int = 1) -> np.ndarray:
    """For every grid cell, the index of the highest point that falls in it.

    points: (N, 3) world metres. Returns (H, W) int64 indices into ``points``, -1 where no point
    lies in the cell. Points outside ``grid.bounds`` (z included, max exclusive) are ignored.
    fill: rounds of hole filling (``fill_holes``); a 240 x 320 view has fewer pixels than the
    cells it covers, so one round closes the one-cell aliasing gaps between its rays.
    """
    b = np.asarray(grid.bounds)
    h, w = grid.shape
    inside = np.all((points >= b[:, 0]) & (points < b[:, 1]), axis=1)
    idx = np.flatnonzero(inside)
    p = points[idx]
    cols = np.floor((p[:, 0] - b[0, 0]) / grid.pixel_size).astype(np.int64).clip(0, w - 1)
    rows = np.floor((p[:, 1] - b[1, 0]) / grid.pixel_size).astype(np.int64).clip(0, h - 1)
    cell = rows * w + cols
    order = np.lexsort((p[:, 2], cell))  # by cell, then by height: the last of each cell is highest
    cell_sorted = cell[order]
    last = np.flatnonzero(np.r_[cell_sorted[1:] != cell_sorted[:-1], True])
    out = np.full(h * w, -1, dtype=np.int64)
    out[cell_sorted[last]] = idx[order[last]]
    return fill_holes(out.reshape(h, w), points[:, 2], fill)


def fill_holes(index: np.ndarray, z: np.ndarray, rounds: int = 1) -> np.ndarray:
    """Give each empty cell (-1) the index of its highest seen 8-neighbour, ``rounds`` times.

    Working on the index (not on colours or heights) keeps every projected quantity consistent:
    a filled cell takes colour, height, object id and relevancy from the same neighbouring point.
    """
    for _ in range(rounds):
        padded = np.pad(index, 1, constant_values=-1)
        h, w = index.shape
        shifts = [padded[1 + dr:1 + dr + h, 1 + dc:1 + dc + w]
                  for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]
        cand = np.stack(shifts)  # (8, H, W)
        heights = np.where(cand >= 0, z[np.maximum(cand, 0)], -np.inf)
        best = np.take_along_axis(cand, heights.argmax(0)[None], 0)[0]
        index = np.where(index >= 0, index, best)
    return index


def gather(values: np.ndarray, index: np.ndarray, fill=0) -> np.ndarray:
    """values (N, ...) gathered by an (H, W) index from ``top_down_index``; ``fill`` where -1."""
    out = values[np.maximum(index, 0)]
    out[index < 0] = fill
    return out


def fuse_heights_and_colours(heights: list[np.ndarray], colours: list[np.ndarray],
                             seen: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fuse V per-view top-down maps.

    heights: V arrays (H, W) float, metres above z_min. colours: V arrays (H, W, 3) uint8.
    seen: V arrays (H, W) bool, the view has a point in the cell.
    Returns (heightmap (H, W) float32 = max over views, colormap (H, W, 3) uint8 = mean over seeing
    views, best_view (H, W) int = the view that gave the maximum height, -1 if no view sees it).
    """
    hs = np.stack([np.where(s, h, -np.inf) for h, s in zip(heights, seen)])  # (V, H, W)
    best = np.argmax(hs, axis=0)
    any_seen = np.isfinite(hs.max(axis=0))
    heightmap = np.where(any_seen, hs.max(axis=0), 0.0).astype(np.float32)
    weights = np.stack(seen).astype(np.float32)[..., None]  # (V, H, W, 1)
    total = np.stack(colours).astype(np.float32) * weights
    colormap = np.round(total.sum(0) / np.maximum(weights.sum(0), 1)).astype(np.uint8)
    return heightmap, colormap, np.where(any_seen, best, -1)
