"""Patchification P and its inverse P^-1 (paper Eq. 1 and Eq. 3).

P cuts an (H, W, 3) image into square crops of side ``p`` every ``s`` pixels; CLIP scores each crop.
P^-1 maps the (m, n) grid of crop scores back to an (H, W) pixel map. Two inverses are offered:

- ``"mean"``: every pixel gets the mean score of the crops that cover it (fold / coverage). This is
  the reference inverse a learner derives; it is exact (constant in -> constant out) but blurs a
  peak by up to one stride.
- ``"bilinear"``: the score grid is read as samples at the crop centres and interpolated bilinearly
  between them, border values replicated (LERF style). Sharper peaks; the option used for picking.

Both are separable linear maps, ``map = L_rows @ scores @ L_cols.T``, with L_rows (H, m) and
L_cols (W, n), so many queries cost one matrix product each.

Grid: crops start at 0, s, 2s, ...; when (H - p) is not a multiple of s one more crop is aligned to
the far border, so every pixel is covered at least once (no zero-coverage edge).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import InputError

UNPATCHIFY_MODES = ("mean", "bilinear")


def _starts(length: int, p: int, s: int) -> np.ndarray:
    """Crop start offsets along one axis; the last crop is flush with the border."""
    if length < p:
        raise InputError(f"image side {length} px is smaller than the patch size p = {p}")
    starts = list(range(0, length - p + 1, s))
    if starts[-1] + p < length:
        starts.append(length - p)
    return np.asarray(starts, dtype=np.int64)


@dataclass(frozen=True)
class PatchGrid:
    """Where the crops of P lie in an image.

    image_shape: (H, W) pixels. patch_size: p. stride: s. rows: (m,) top row of each crop row;
    cols: (n,) left column of each crop column. Crop (i, j) covers rows[i]:rows[i]+p, cols[j]:cols[j]+p.
    """

    image_shape: tuple[int, int]
    patch_size: int
    stride: int
    rows: np.ndarray
    cols: np.ndarray

    @staticmethod
    def make(image_shape: tuple[int, int], patch_size: int, stride: int) -> "PatchGrid":
        if patch_size < 1 or stride < 1:
            raise InputError(f"patch size and stride must be >= 1, got p={patch_size}, s={stride}")
        h, w = int(image_shape[0]), int(image_shape[1])
        return PatchGrid((h, w), int(patch_size), int(stride), _starts(h, patch_size, stride),
                         _starts(w, patch_size, stride))

    @property
    def shape(self) -> tuple[int, int]:
        """(m, n): crop rows and crop columns."""
        return len(self.rows), len(self.cols)

    @property
    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(m,) row and (n,) column coordinates of the crop centres, in pixel-centre units."""
        half = (self.patch_size - 1) / 2.0
        return self.rows + half, self.cols + half


def patchify(image: np.ndarray, patch_size: int, stride: int) -> tuple[np.ndarray, PatchGrid]:
    """P: image (H, W, C) -> crops (m * n, p, p, C) in row-major grid order, and their grid.

    The crops are a copy (contiguous), same dtype as the image.
    """
    if image.ndim != 3:
        raise InputError(f"patchify expects an (H, W, C) image, got shape {image.shape}")
    grid = PatchGrid.make(image.shape[:2], patch_size, stride)
    p, c = grid.patch_size, image.shape[2]
    # A rendered view's RGB is a strided slice of its RGBA buffer; gathering crops from it costs
    # ~35 ms a view against ~3 ms from a contiguous copy.
    windows = np.lib.stride_tricks.sliding_window_view(np.ascontiguousarray(image), (p, p, c))  # (H', W', 1, p, p, C)
    crops = windows[grid.rows][:, grid.cols, 0]  # (m, n, p, p, C), a copy
    return crops.reshape(-1, p, p, c), grid


def needed_patches(grid: PatchGrid, used: np.ndarray, mode: str) -> np.ndarray:
    """(m, n) bool: crops whose score reaches a pixel in ``used`` ((H, W) bool) through the P^-1 of
    ``mode``, i.e. has a nonzero weight there; the others need not be encoded.

    "mean": a crop reaches the pixels inside it. "bilinear": a crop centre reaches the pixels
    between its neighbouring centres (less than one stride away), the border ones beyond it too.
    Read off the separable operators themselves, so it is exact for both: a skipped crop's score
    never moves a used pixel (``tests/test_patches.py``).
    """
    if used.shape != grid.image_shape:
        raise InputError(f"used mask {used.shape} does not match the image {grid.image_shape}")
    l_r, l_c = unpatchify_operators(grid, mode)  # (H, m), (W, n)
    rows = np.einsum("hm,hw->mw", (l_r > 0).astype(np.float32), used.astype(np.float32))  # einsum: see unpatchify
    return np.einsum("mw,wn->mn", rows, (l_c > 0).astype(np.float32)) > 0


def _cover_matrix(length: int, starts: np.ndarray, p: int) -> np.ndarray:
    """(length, k) indicator: pixel r lies inside crop k along this axis."""
    r = np.arange(length)[:, None]
    return ((r >= starts[None]) & (r < starts[None] + p)).astype(np.float64)


def _interp_matrix(length: int, centres: np.ndarray) -> np.ndarray:
    """(length, k) weights of linear interpolation between crop centres, border replicated."""
    r = np.arange(length, dtype=np.float64)
    eye = np.eye(len(centres))
    return np.stack([np.interp(r, centres, eye[k]) for k in range(len(centres))], axis=1)


def unpatchify_operators(grid: PatchGrid, mode: str = "mean") -> tuple[np.ndarray, np.ndarray]:
    """The separable P^-1 of ``mode``: (L_rows (H, m), L_cols (W, n)), float32, rows sum to 1.

    Cached per (image shape, p, s, mode): every observation of a run shares the same grids.
    """
    if mode not in UNPATCHIFY_MODES:
        raise InputError(f"unknown unpatchify mode {mode!r}; choose one of {UNPATCHIFY_MODES}")
    return _operators(grid.image_shape, grid.patch_size, grid.stride, mode)


@lru_cache(maxsize=64)
def _operators(image_shape: tuple[int, int], p: int, s: int, mode: str) -> tuple[np.ndarray, np.ndarray]:
    grid = PatchGrid.make(image_shape, p, s)
    l_r, l_c = _build_operators(grid, mode)
    l_r, l_c = l_r.astype(np.float32), l_c.astype(np.float32)
    l_r.flags.writeable = l_c.flags.writeable = False  # shared by every caller
    return l_r, l_c


def _build_operators(grid: PatchGrid, mode: str) -> tuple[np.ndarray, np.ndarray]:
    h, w = grid.image_shape
    if mode == "mean":
        a_r = _cover_matrix(h, grid.rows, grid.patch_size)
        a_c = _cover_matrix(w, grid.cols, grid.patch_size)
        # Coverage is separable (crop = row band x column band), so dividing each factor by its
        # own count divides the folded sum by the 2-D coverage count.
        return a_r / a_r.sum(1, keepdims=True), a_c / a_c.sum(1, keepdims=True)
    if mode == "bilinear":
        cr, cc = grid.centres
        return _interp_matrix(h, cr), _interp_matrix(w, cc)
    raise AssertionError(mode)


def unpatchify(scores: np.ndarray, grid: PatchGrid, mode: str = "mean") -> np.ndarray:
    """P^-1 (Eq. 1, Eq. 3): crop scores -> pixel map.

    scores: (m, n), (m * n,), or (K, m, n) for K queries. Returns (H, W) or (K, H, W) float32.
    """
    m, n = grid.shape
    s = np.asarray(scores, dtype=np.float32)
    single = s.ndim < 3
    s = s.reshape(-1, m, n)
    l_r, l_c = unpatchify_operators(grid, mode)
    # (K, H, W) = L_rows (H, m) @ S (K, m, n) @ L_cols.T (n, W). Plain einsum, not matmul: these
    # products are tiny, and a multi-threaded BLAS on a shared 2-core machine spins for ~10-50 ms.
    out = np.einsum("khn,wn->khw", np.einsum("hm,kmn->khn", l_r, s), l_c)
    return out[0] if single else out


def coverage(grid: PatchGrid) -> np.ndarray:
    """(H, W) int: how many crops cover each pixel (>= 1 everywhere by construction of the grid)."""
    h, w = grid.image_shape
    a_r = _cover_matrix(h, grid.rows, grid.patch_size)
    a_c = _cover_matrix(w, grid.cols, grid.patch_size)
    return np.rint(a_r.sum(1)[:, None] * a_c.sum(1)[None]).astype(np.int64)
