"""Textual relevancy R_text (paper Eq. 1): CLIP cosine between every image crop and a phrase.

    R_text(P(o), l) = P^-1(E_patch . E_l^T)

E_patch (m * n, D) are the L2-normalised CLIP image embeddings of the crops of P(o) (computed once
per image and cached by the extractor), E_l (1, D) the text embedding of the phrase l. The product
is a cosine per crop; P^-1 (``patches.unpatchify``) spreads it back over the pixels.

Normalisation (``normalize_map``): per-map min-max to [0, 1] over the valid pixels. Raw CLIP
cosines sit in a narrow band that differs per model, so only their order within one map carries
meaning. A map with no contrast (max - min below ``eps``) carries no location information and is
returned as all ones: "no preference", the neutral element of the element-wise product the pick
model applies to it (paper Sec. III-B), and never NaN. Invalid pixels (NaN, e.g. top-down cells no
camera sees) become 0.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np

from ..errors import InputError
from .patches import PatchGrid, needed_patches, patchify, unpatchify

NORMALIZE_EPS = 1e-6
"""Contrast (max - min) below which a map counts as constant."""


@dataclass(frozen=True)
class PatchEmbeddings:
    """E_patch of one image.

    embeddings: (m, n, D) float32, L2-normalised rows (zeros where not encoded). grid: where the
    crops lie. encoded: (m, n) bool, False for crops skipped because no used pixel needs them.
    """

    embeddings: np.ndarray
    grid: PatchGrid
    encoded: np.ndarray | None = None

    def features(self) -> np.ndarray:
        """(D, m, n) float32 dense patch-feature grid (the layout a CLIPort-style decoder takes)."""
        return np.ascontiguousarray(self.embeddings.transpose(2, 0, 1))


def _to_numpy(x) -> np.ndarray:
    """torch tensor or array -> float32 numpy (CPU)."""
    if hasattr(x, "detach"):
        x = x.detach().float().cpu().numpy()
    return np.asarray(x, dtype=np.float32)


def embed_patches(backend, image: np.ndarray, patch_size: int, stride: int, batch_size: int = 256,
                  used: np.ndarray | None = None, unpatchify_mode: str = "bilinear",
                  cache: CropCache | None = None) -> PatchEmbeddings:
    """P then the CLIP image encoder: image (H, W, 3) uint8 -> PatchEmbeddings (m, n, D).

    used: optional (H, W) bool of the pixels that will be read (e.g. those of a camera view that
    land in the workspace); crops that cannot reach them through the P^-1 of ``unpatchify_mode``
    are not encoded (``needed_patches``).
    Crops are encoded in batches of ``batch_size`` (``encode_crops``; the backend resizes each to its
    input size), those in ``cache`` taken from it.
    """
    return embed_images(backend, [image], patch_size, stride, batch_size, None if used is None else [used],
                        unpatchify_mode, cache)[0]


def embed_images(backend, images: Sequence[np.ndarray], patch_size: int, stride: int, batch_size: int = 256,
                 used: Sequence[np.ndarray] | None = None, unpatchify_mode: str = "bilinear",
                 cache: CropCache | None = None) -> list[PatchEmbeddings]:
    """``embed_patches`` of several images, their crops pooled into shared encoder batches; a crop
    repeated pixel for pixel, within an image or across them, is encoded once (``distinct_crops``),
    and not at all when ``cache`` holds it."""
    crops, grids, encoded = [], [], []
    for i, image in enumerate(images):
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise InputError(f"expected an (H, W, 3) uint8 image, got {image.shape} {image.dtype}")
        c, grid = patchify(image, patch_size, stride)  # (m * n, p, p, 3)
        crops.append(c)
        grids.append(grid)
        encoded.append(np.ones(grid.shape, bool) if used is None else needed_patches(grid, used[i], unpatchify_mode))
    all_crops = np.concatenate(crops)
    todo = np.flatnonzero(np.concatenate([e.reshape(-1) for e in encoded]))
    first, inverse = distinct_crops(all_crops[todo])
    distinct_emb = encode_crops(backend, all_crops[todo[first]], batch_size, cache)
    emb = np.zeros((len(all_crops), backend.embed_dim), np.float32)  # skipped crops stay 0 (cosine 0)
    emb[todo] = distinct_emb[inverse]
    out, start = [], 0
    for grid, enc in zip(grids, encoded):
        k = enc.size
        out.append(PatchEmbeddings(emb[start:start + k].reshape(*grid.shape, -1), grid, enc))  # (m, n, D)
        start += k
    return out


def distinct_crops(crops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-identical crops, to encode once: crops (N, p, p, 3) -> (first (K,), inverse (N,)).

    ``crops[first]`` are the K distinct crops (in the order of their bytes) and
    ``crops[first][inverse] == crops``. An observation repeats many crops exactly (the plain table,
    the plain kit tray): 15-34 % of the view crops and 23-63 % of the top-down ones in the val scenes
    of ``benchmarks/bench_observation.py``, whose ``--paired`` run puts the time saved at a fifth.
    """
    rows = np.ascontiguousarray(crops).reshape(len(crops), int(np.prod(crops.shape[1:])))
    keys = rows.view(np.dtype((np.void, rows.shape[1]))).ravel()  # one opaque key of p * p * 3 bytes per crop
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


CropCache = dict[bytes, np.ndarray]
"""Embeddings (D,) of crops already encoded, keyed by the crops' bytes (square crops: a key's length
fixes p; one backend's). ``RelevancyExtractor.episode`` keeps one for the observations of an episode."""


def encode_crops(backend, crops: np.ndarray, batch_size: int, cache: CropCache | None = None) -> np.ndarray:
    """The image tower on crops (K, p, p, 3) uint8 -> (K, D) float32 unit rows, in batches of
    ``batch_size``; the rows ``cache`` holds are copied from it, the others encoded and added to it."""
    if cache is None:
        keys, todo = [], np.arange(len(crops))
    else:
        keys = [c.tobytes() for c in crops]
        todo = np.asarray([i for i, key in enumerate(keys) if key not in cache], dtype=np.int64)
    emb = np.zeros((len(crops), backend.embed_dim), np.float32)
    for i in range(0, len(todo), batch_size):
        rows = todo[i:i + batch_size]
        emb[rows] = _to_numpy(backend.encode_images(crops[rows]))
    for i, key in enumerate(keys):  # a new row is kept, a cached one copied in
        emb[i] = cache.setdefault(key, emb[i].copy())
    return emb


def warn_unknown_words(backend, phrase: str) -> list[str]:
    """``warnings.warn`` when the backend never saw some word of ``phrase`` (returns those words),
    and when the phrase is longer than the text tower's context (its end would be cut silently)."""
    unknown = backend.unknown_words(phrase)
    if unknown:
        warnings.warn(f"backend {backend.name!r} does not know the word(s) {unknown} in {phrase!r}; "
                      "the relevancy map is returned but is not meaningful for them", stacklevel=3)
    count = getattr(backend, "token_count", None)  # duck-typed backends (tests, notebooks) may not count
    tokens, context = (count(phrase), backend.context_length) if count else (None, None)
    if tokens is not None and context is not None and tokens > context:
        warnings.warn(f"{phrase!r} takes {tokens} tokens but backend {backend.name!r} reads only {context}: "
                      "its end is cut off; shorten the phrase", stacklevel=3)
    return unknown


def encode_phrases(backend, phrases: Sequence[str], warn_unknown: bool = True) -> np.ndarray:
    """E_l for each phrase: (K, D) float32, L2-normalised. Warns about words the model never saw."""
    phrases = list(phrases)
    for phrase in phrases:
        if not isinstance(phrase, str) or not phrase.strip():
            raise InputError("empty phrase: give the object to find, e.g. 'red block'")
        if warn_unknown:
            warn_unknown_words(backend, phrase)
    return _to_numpy(backend.encode_text(phrases))


def patch_scores(patches: PatchEmbeddings, queries: np.ndarray) -> np.ndarray:
    """E_patch . q^T for K query embeddings: queries (K, D) or (D,) -> (K, m, n) cosines."""
    q = np.atleast_2d(np.asarray(queries, dtype=np.float32))
    return np.einsum("mnd,kd->kmn", patches.embeddings, q)


def textual_relevancy(patches: PatchEmbeddings, text_embedding: np.ndarray, unpatchify_mode: str = "bilinear") -> np.ndarray:
    """Eq. 1: raw (un-normalised) cosine map. text_embedding (D,) -> (H, W); (K, D) -> (K, H, W)."""
    scores = patch_scores(patches, text_embedding)  # (K, m, n)
    maps = unpatchify(scores, patches.grid, unpatchify_mode)  # (K, H, W)
    return maps[0] if np.ndim(text_embedding) == 1 else maps


@lru_cache(maxsize=16)
def _gaussian_matrix(n: int, sigma: float) -> np.ndarray:
    """(n, n) float32 row-normalised Gaussian weights (truncated at the borders, then renormalised)."""
    i = np.arange(n, dtype=np.float64)
    g = np.exp(-0.5 * ((i[:, None] - i[None]) / sigma) ** 2)
    g[g < 1e-4] = 0.0
    return (g / g.sum(1, keepdims=True)).astype(np.float32)


def smooth_map(raw: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of an (H, W) map, sigma in cells; NaN cells are ignored (and stay NaN).

    Why: P^-1 puts a crop's score at its centre (bilinear) and the views add perspective offsets,
    so the multi-view peak of a small object often sits 1-5 cells off its top face. Measured on
    put-block-in-bowl with tiny-sim (``bench_relevancy.py``), sigma = 5 cells (1.6 cm) raised the
    multi-view pick argmax-on-block rate from 83 % to 97 % (30 seen-colour test scenes) and from
    45 % to 85 % (20 val scenes).
    """
    if sigma <= 0:
        return np.asarray(raw, np.float32)
    x = np.asarray(raw, np.float32)
    valid = np.isfinite(x).astype(np.float32)
    g_r, g_c = _gaussian_matrix(x.shape[0], float(sigma)), _gaussian_matrix(x.shape[1], float(sigma))
    num = np.einsum("hk,kw->hw", np.einsum("hi,iw->hw", g_r, np.where(valid > 0, x, 0.0)), g_c)  # no BLAS
    den = np.einsum("hk,kw->hw", np.einsum("hi,iw->hw", g_r, valid), g_c)
    out = np.full(x.shape, np.nan, np.float32)
    np.divide(num, den, out=out, where=(den > 1e-6) & (valid > 0))
    return out


def normalize_map(raw: np.ndarray, eps: float = NORMALIZE_EPS) -> np.ndarray:
    """Min-max to [0, 1] over finite pixels; constant map -> ones; NaN pixels -> 0. (H, W) float32."""
    raw = np.asarray(raw, dtype=np.float64)
    valid = np.isfinite(raw)
    out = np.zeros(raw.shape, np.float32)
    if not valid.any():
        return out
    lo, hi = raw[valid].min(), raw[valid].max()
    if hi - lo < eps:
        out[valid] = 1.0  # no contrast: no preference (see module docstring)
        return out
    out[valid] = ((raw[valid] - lo) / (hi - lo)).astype(np.float32)
    return out
