"""What the agent observes: the raw camera views and their fused top-down maps.

Shapes (defaults): each view (240, 320) at fast size or (480, 640) faithful; top-down (320, 160).
Each view keeps what multi-view relevancy fusion needs later: its camera (intrinsics, pose) and its
metric depth, so any per-pixel value can be lifted to world points and projected top-down.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .cameras import CameraConfig, backproject
from .fusion import fuse_heights_and_colours, gather, top_down_index
from .geometry import DEFAULT_GRID, Grid


@dataclass(frozen=True)
class CameraView:
    """One rendered view.

    rgb: (H, W, 3) uint8. depth: (H, W) float32 metres along the optical axis.
    segmentation: (H, W) int32 pybullet body id, -1 for empty space (simulation ground truth,
    never an input of the learned models; used by tests and the oracle-free metrics).
    """

    camera: CameraConfig
    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray | None = None

    def points(self) -> np.ndarray:
        """(H, W, 3) float32 world points of every pixel."""
        if self.depth is None or not np.all(np.isfinite(self.depth)):
            raise InputError(f"view {self.camera.name!r} has missing or non-finite depth; "
                             "render it with depth (the relevancy fusion needs world points)")
        return backproject(self.depth, self.camera)

    def top_down_index(self, grid: Grid = DEFAULT_GRID) -> np.ndarray:
        """(Hg, Wg) index into this view's flattened pixels of the highest point per cell, -1 none."""
        return top_down_index(self.points().reshape(-1, 3), grid)


@dataclass(frozen=True)
class TopDown:
    """Fused orthographic maps on ``grid`` (rows along world y, columns along world x).

    colormap: (H, W, 3) uint8. heightmap: (H, W) float32 metres above grid z_min.
    segmentation: (H, W) int32 body id of the highest point, -1 where no object (ground truth).
    """

    colormap: np.ndarray
    heightmap: np.ndarray
    segmentation: np.ndarray
    grid: Grid = DEFAULT_GRID

    def rgbd(self) -> np.ndarray:
        """(H, W, 4) float32: RGB in [0, 1] then height in metres; the models' input."""
        return np.concatenate([self.colormap / 255.0, self.heightmap[..., None]], -1).astype(np.float32)


@dataclass(frozen=True)
class Observation:
    """Views from every camera plus the fused top-down maps (computed once, on construction)."""

    views: tuple[CameraView, ...]
    top_down: TopDown = field(default=None)
    view_indices: tuple[np.ndarray, ...] = field(default=None, repr=False)
    """Per view, its (Hg, Wg) cell-to-pixel index (see ``CameraView.top_down_index``)."""

    @staticmethod
    def from_views(views: tuple[CameraView, ...], grid: Grid = DEFAULT_GRID) -> "Observation":
        """Back-project every view, project it top-down and fuse (max height, mean colour)."""
        z_min = np.asarray(grid.bounds)[2, 0]
        indices, heights, colours, segs = [], [], [], []
        for view in views:
            pts = view.points().reshape(-1, 3)
            index = top_down_index(pts, grid)
            indices.append(index)
            heights.append(gather(pts[:, 2], index, 0.0) - z_min)
            colours.append(gather(view.rgb.reshape(-1, 3), index, 0))
            seg = view.segmentation if view.segmentation is not None else np.full(view.depth.shape, -1)
            segs.append(gather(seg.reshape(-1).astype(np.int32), index, -1))
        heightmap, colormap, best = fuse_heights_and_colours(heights, colours, [i >= 0 for i in indices])
        seg_stack = np.stack(segs)
        segmentation = np.where(best >= 0, np.take_along_axis(seg_stack, best.clip(0)[None], 0)[0], -1)
        top = TopDown(colormap, heightmap, segmentation.astype(np.int32), grid)
        return Observation(tuple(views), top, tuple(indices))

    def view(self, name: str) -> CameraView:
        for v in self.views:
            if v.camera.name == name:
                return v
        raise KeyError(f"no view named {name!r}; views are {[v.camera.name for v in self.views]}")
