"""What every figure shares: the drawing convention, pyplot on demand, tensor -> numpy, feature -> RGB.

The convention, stated once for every figure and notebook: **a top-down map is seen from above,
world +y up the page and world +x to the right.** Top-down arrays are (rows along world y, columns
along world x; ``gem_lite.perception.geometry``), so they are drawn with ``origin="lower"``
(``TOP_DOWN_ORIGIN``, ``show_top_down``): row 0 (y_min) at the bottom, a yaw turns counter-clockwise
on the page. Camera views are ordinary images (row 0 at the top). Marks are given as (row u,
column v) pixels, plotted at (x = v, y = u), unless a name says metres (then ``world_extent``).
pyplot is imported inside each function, so importing a figure module never picks a backend (in a
notebook the inline backend shows the returned figure; tests run with Agg).
"""
from __future__ import annotations

import numpy as np

TARGET_COLOUR = "white"
HIT_COLOUR, MISS_COLOUR, NEUTRAL_COLOUR = "lime", "red", "white"


def _plt():
    import matplotlib.pyplot as plt

    return plt


def _numpy(x) -> np.ndarray:
    """torch tensor or array -> numpy (CPU, detached)."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


TOP_DOWN_ORIGIN = "lower"
"""imshow origin of every top-down array: row 0 (world y_min) at the bottom, so +y points up."""


def world_extent(grid) -> tuple[float, float, float, float]:
    """imshow extent (left, right, bottom, top) in metres of a top-down grid drawn with
    ``TOP_DOWN_ORIGIN``: x to the right, y up."""
    b = np.asarray(grid.bounds)
    return float(b[0, 0]), float(b[0, 1]), float(b[1, 0]), float(b[1, 1])


def show_top_down(ax, image, grid=None, **kwargs):
    """``imshow`` of a top-down array (H, W) or (H, W, 3) in the kit's convention; with ``grid`` the
    axes read in metres (``world_extent``), else in cells (x = column v, y = row u)."""
    extent = None if grid is None else world_extent(grid)
    return ax.imshow(image, origin=TOP_DOWN_ORIGIN, extent=extent, **kwargs)


def to_rgb(features, lim: float | None = None) -> np.ndarray:
    """(C, H, W) signed features -> (H, W, 3) float in [0, 1]: channels 0-2 (repeated if C < 3),
    scaled by one limit (default: their largest magnitude) so that zero is mid-grey in all three."""
    f = _numpy(features).astype(np.float64)
    if f.ndim != 3:
        raise ValueError(f"expected (C, H, W) features, got shape {f.shape}")
    f = f[[i % f.shape[0] for i in range(3)]]
    lim = max(float(np.abs(f).max()) if lim is None else float(lim), 1e-12)
    return np.clip(0.5 + 0.5 * f / lim, 0.0, 1.0).transpose(1, 2, 0)


def _clean(ax) -> None:
    ax.set_xticks([])
    ax.set_yticks([])
