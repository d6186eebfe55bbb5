"""Multi-view fusion of per-pixel relevancies into one top-down map (paper Sec. III-A, Fig. 2b).

Eq. 1 gives one pixel map per camera view. GEM lifts every view's pixels to world points with the
depth and the camera intrinsics/extrinsics, merges the views into one point cloud whose points are
labelled with their relevancy, and projects that cloud top-down onto the heightmap grid.

Two merges of the labelled cloud are offered:

- ``"highest"``: the literal projection, the highest point of the merged cloud wins each cell
  (exactly how ``Observation.top_down`` fuses heights). A cell's value then comes from one view.
- ``"mean"``: each view first projects its own cloud (highest point per cell, the cached
  ``obs.view_indices``), then the cell averages over the views that see it (OpenScene-style).
  Table cells are seen by all views at nearly equal height, so "highest" picks one by depth
  noise; the mean uses all of them.

Cells no view sees get ``fill`` (NaN by default, so the caller can normalise over seen cells only).
At the default 240 x 320 view size a view pixel spans up to ~4 mm on the far table, so some
3.125 mm cells get no ray; perception already fills one-cell gaps in each view's index, and
``fill_holes`` closes what remains (cells no view sees) with the mean of their seen neighbours, so
the map the pick model multiplies has no speckle of zeros.
Back-projection itself is ``gem_lite.perception`` (``CameraView.points``, ``top_down_index``).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from gem_lite.perception.fusion import gather, top_down_index
from gem_lite.perception.geometry import Grid
from gem_lite.perception.observation import CameraView, Observation

from ..errors import InputError

MERGE_MODES = ("mean", "highest")


def check_depth(view: CameraView) -> None:
    """Raise a clear ValueError when a view cannot be lifted to world points."""
    if view.depth is None:
        raise InputError(f"view {view.camera.name!r} has no depth image; multi-view relevancy needs "
                         "metric depth per view (render with depth, or use multi_view=False)")
    if view.depth.shape != view.rgb.shape[:2]:
        raise InputError(f"view {view.camera.name!r}: depth {view.depth.shape} does not match "
                         f"rgb {view.rgb.shape[:2]}")
    if not np.all(np.isfinite(view.depth)):
        raise InputError(f"view {view.camera.name!r} has non-finite depth values")


def lift_views(views: Sequence[CameraView], pixel_values: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The labelled point cloud: every pixel of every view as a world point with its value.

    views: V camera views. pixel_values: V arrays (H_v, W_v), e.g. Eq. 1 maps of each view.
    Returns (points (N, 3) float32 world metres, values (N,) float32), N = sum of H_v * W_v.
    """
    check_values(views, pixel_values)
    pts = [view.points().reshape(-1, 3) for view in views]
    vals = [np.asarray(value, dtype=np.float32).reshape(-1) for value in pixel_values]
    return np.concatenate(pts), np.concatenate(vals)


def check_values(views: Sequence[CameraView], pixel_values: Sequence[np.ndarray]) -> None:
    """Raise a clear error unless there is one value map per view, each of its view's image size,
    and every view can be lifted to world points (``check_depth``)."""
    if len(views) != len(pixel_values):
        raise InputError(f"{len(views)} views but {len(pixel_values)} value maps")
    for view, value in zip(views, pixel_values):
        check_depth(view)
        if value.shape != view.depth.shape:
            raise InputError(f"view {view.camera.name!r}: value map {value.shape} != image {view.depth.shape}")


def project_top_down(points: np.ndarray, values: np.ndarray, grid: Grid, fill: float = np.nan) -> np.ndarray:
    """Orthographic projection of a labelled cloud: (H, W) float32, value of the highest point per cell."""
    index = top_down_index(points, grid)
    return gather(values.astype(np.float32), index, fill).astype(np.float32)


def merged_index(obs: Observation) -> np.ndarray:
    """(Hg, Wg) int64: per cell of ``obs.top_down.grid``, the highest point of the merged cloud as an
    index into all views' pixels flattened in view order (-1 where none), i.e. the "highest" merge
    of ``project_top_down(*lift_views(...))`` without the values. It depends on the depth only, so
    the extractor computes it once per observation and every phrase is then one gather."""
    for view in obs.views:
        check_depth(view)
    points = np.concatenate([view.points().reshape(-1, 3) for view in obs.views])
    return top_down_index(points, obs.top_down.grid)


def _view_indices(obs: Observation) -> tuple[np.ndarray, ...]:
    """Per view, its (Hg, Wg) cell-to-pixel index; cached on the observation when it was fused."""
    if obs.view_indices is not None and len(obs.view_indices) == len(obs.views):
        return obs.view_indices
    return tuple(v.top_down_index(obs.top_down.grid) for v in obs.views)


def used_view_pixels(obs: Observation) -> tuple[np.ndarray, ...]:
    """Per view, (H_v, W_v) bool: the pixels that some top-down cell reads (its highest point there).

    Both merges read only these pixels, so crops elsewhere in a view need not be scored.
    """
    out = []
    for view, index in zip(obs.views, _view_indices(obs)):
        used = np.zeros(view.depth.size, bool)
        used[index[index >= 0]] = True
        out.append(used.reshape(view.depth.shape))
    return tuple(out)


def fuse_views(obs: Observation, pixel_values: Sequence[np.ndarray], merge: str = "mean",
               fill: float = np.nan, index: np.ndarray | None = None) -> np.ndarray:
    """Per-view pixel maps -> one top-down map on ``obs.top_down.grid`` (Fig. 2b).

    pixel_values: one (H_v, W_v) map per ``obs.views`` entry, in view order. index: the observation's
    ``merged_index`` when the caller has it ("highest" only; computed here otherwise).
    Returns (Hg, Wg) float32.
    """
    if merge not in MERGE_MODES:
        raise InputError(f"unknown merge {merge!r}; choose one of {MERGE_MODES}")
    check_values(obs.views, pixel_values)
    grid = obs.top_down.grid
    if merge == "highest":
        values = np.concatenate([np.asarray(v, np.float32).reshape(-1) for v in pixel_values])
        return gather(values, merged_index(obs) if index is None else index, fill).astype(np.float32)
    total = np.zeros(grid.shape, np.float64)
    count = np.zeros(grid.shape, np.int64)
    for index, value in zip(_view_indices(obs), pixel_values):
        seen = index >= 0
        total += np.where(seen, gather(np.asarray(value, np.float64).reshape(-1), index, 0.0), 0.0)
        count += seen
    out = np.full(grid.shape, fill, np.float32)
    np.divide(total, count, out=out, where=count > 0, casting="unsafe")
    return out


def fill_holes(top: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Fill NaN cells with the mean of their finite 3 x 3 neighbours, ``iterations`` times.

    top: (H, W) float with NaN holes. Returns a new float32 array; holes wider than
    2 * iterations cells stay NaN. Seen cells are never changed.
    """
    out = np.asarray(top, np.float32).copy()
    for _ in range(iterations):
        holes = np.isnan(out)
        if not holes.any():
            break
        valid = (~holes).astype(np.float32)
        vals = np.where(holes, 0.0, out)
        pv, pw = np.pad(vals, 1), np.pad(valid, 1)
        h, w = out.shape
        total = sum(pv[i:i + h, j:j + w] for i in range(3) for j in range(3))
        count = sum(pw[i:i + h, j:j + w] for i in range(3) for j in range(3))
        fillable = holes & (count > 0)
        out[fillable] = total[fillable] / count[fillable]
    return out
