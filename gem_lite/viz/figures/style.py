"""What every figure shares: pyplot on demand, tensor -> numpy, feature -> RGB, axes cleaning.

Conventions (``gem_lite.perception.geometry``): top-down arrays are (rows along world y, columns
along world x), drawn with ``imshow`` so row 0 (y_min) is at the top; world extents are passed so
the axes read in metres. Marks are given as (row u, column v) pixels unless a name says metres.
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


def world_extent(grid) -> tuple[float, float, float, float]:
    """imshow extent (left, right, bottom, top) in metres of a top-down grid: x right, y down."""
    b = np.asarray(grid.bounds)
    return float(b[0, 0]), float(b[0, 1]), float(b[1, 1]), float(b[1, 0])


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
