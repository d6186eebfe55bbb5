"""The relevancy extractor R of paper Sec. III-A: observation + (l^p, l^q) -> relevancy maps.

    textual  R_text   Eq. 1 on every camera view, lifted to world points and projected top-down
                      (multi_view=True), or Eq. 1 on the top-down colormap only (the ablation)
    visual   R_visual Eqs. 2-3 on the top-down colormap, None when the crop database misses
    fused    w * R_text + (1 - w) * R_visual, or R_text alone when R_visual is None

All maps are (H, W) float32 in [0, 1] on ``obs.top_down.grid`` (rows along world y, columns along
world x): raw cosines, the multi-view textual map Gaussian-smoothed (``smooth_sigma``, a kit
addition: it moves the peak from a small object's edge onto it), then normalised as ``textual.normalize_map`` documents. Patch embeddings are computed once per
observation and cached (an LRU keyed by object identity), so any number of phrases is nearly free;
within ``episode()`` a crop already encoded for an earlier observation is not encoded again.

Shapes: H, W top-down grid (320, 160); m, n crop grid (19, 9 at p = 32, s = 16); D embed width.
"""
from __future__ import annotations

from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from gem_lite.config import ConfigBase
from gem_lite.perception.observation import Observation

from ..errors import InputError
from .language import parse_instruction
from .multiview import MERGE_MODES, check_depth, fill_holes, fuse_views, merged_index, used_view_pixels
from .patches import UNPATCHIFY_MODES, unpatchify
from .textual import (CropCache, PatchEmbeddings, embed_images, embed_patches, encode_phrases, normalize_map, smooth_map,
                      textual_relevancy, warn_unknown_words)
from .visual import CropDatabase, Retrieval, fuse_relevancy, query_crop, retrieval_threshold, visual_relevancy


@dataclass(frozen=True)
class RelevancyConfig(ConfigBase):
    """Relevancy settings; the switches name the paper's Table III ablation rows.

    patch_size, stride: p and s of Eq. 1 (3.125 mm top-down px: p = 24 is 7.5 cm, a block and
        its margin). Chosen on val scenes (``benchmarks/bench_relevancy.py --split val --scenes 30``,
        put-block-in-bowl seen and unseen, stack-block-pyramid-seq; README "Protocol"): p = 24 with
        view merge "highest" put the multi-view fused argmax on target for 97 / 93 / 97 % of picks
        (p = 32 with "mean", the earlier default, 83 / 80 / 83 %); s = 16 is needed (s = p halves it).
    view_patch_size, view_stride: p and s on the camera views; None: the top-down values.
    unpatchify: P^-1, "bilinear" (default, sharper peak for picking) or "mean" (reference fold).
    multi_view: textual map from all camera views (paper) or top-down only ("w.o Multi-view Relevancy").
    view_names: camera views used by the multi-view map, e.g. ("front",); None: all of them.
    view_merge: "highest" (default; the paper's projection of the merged cloud) or "mean" (see
        ``multiview``). fill_holes: iterations of
        ``multiview.fill_holes`` on the fused map (cells no view sees); 0 leaves them at 0.
    smooth_sigma: Gaussian blur (cells) of the raw multi-view textual map before normalisation
        (``textual.smooth_map``); 0 turns it off. Single-view and visual maps are not blurred.
    use_visual: add Eqs. 2-3 when a crop database is given ("w.o Visual Relevancy Map" when False).
    text_visual_ratio: w of the fusion; the paper uses 0.8.
    retrieval_threshold: tau of Eq. 2; None takes the backend's calibrated value.
    batch_size: crops per encoder call. cache_size: observations whose patch embeddings are kept.
    Frozen (cached embeddings depend on it): vary it with ``dataclasses.replace``.
    """

    patch_size: int = 24
    stride: int = 16
    view_patch_size: int | None = None
    view_stride: int | None = None
    unpatchify: str = "bilinear"
    multi_view: bool = True
    view_names: tuple[str, ...] | None = None
    view_merge: str = "highest"
    fill_holes: int = 3
    smooth_sigma: float = 5.0
    use_visual: bool = True
    text_visual_ratio: float = 0.8
    retrieval_threshold: float | None = None
    batch_size: int = 256
    cache_size: int = 4

    def __post_init__(self):
        if self.unpatchify not in UNPATCHIFY_MODES:
            raise InputError(f"unpatchify must be one of {UNPATCHIFY_MODES}, got {self.unpatchify!r}")
        if self.view_merge not in MERGE_MODES:
            raise InputError(f"view_merge must be one of {MERGE_MODES}, got {self.view_merge!r}")
        if not 0.0 <= self.text_visual_ratio <= 1.0:
            raise InputError(f"text_visual_ratio must be in [0, 1], got {self.text_visual_ratio}")


@dataclass
class PhraseMaps:
    """Maps of one phrase, each (H, W) float32 in [0, 1] (visual None on a retrieval miss).
    peak_cosine: the largest raw cosine of Eq. 1 before smoothing and min-max normalisation, the
    scale the [0, 1] maps hide (a map of a phrase that matches nothing looks just as confident)."""

    phrase: str
    textual: np.ndarray
    visual: np.ndarray | None
    fused: np.ndarray
    retrieval: Retrieval | None = None
    peak_cosine: float = float("nan")


@dataclass
class RelevancyMaps:
    """R^p and R^q of one observation. ``stack()`` -> (2, H, W) fused [pick, place] for the models."""

    pick: PhraseMaps
    place: PhraseMaps

    def stack(self) -> np.ndarray:
        return np.stack([self.pick.fused, self.place.fused])


class ObservationPatches:
    """Cached E_patch of one observation, each part computed on first use.

    top_down: of the top-down colormap (Eq. 3, single-view Eq. 1, patch features).
    views: of each camera view (multi-view Eq. 1), encoding only the crops whose score reaches, through
    P^-1, a pixel that the top-down map reads (the rest of a view never reaches it).
    """

    def __init__(self, obs: Observation, backend, config: "RelevancyConfig", crops: CropCache | None = None):
        self._obs, self._backend, self._cfg, self._crops = obs, backend, config, crops
        self.view_obs = select_views(obs, config.view_names)  # the views Eq. 1 runs on
        self._top: PatchEmbeddings | None = None
        self._views: tuple[PatchEmbeddings, ...] | None = None
        self._merged: np.ndarray | None = None

    @property
    def top_down(self) -> PatchEmbeddings:
        if self._top is None:
            cfg = self._cfg
            self._top = embed_patches(self._backend, self._obs.top_down.colormap, cfg.patch_size, cfg.stride,
                                      cfg.batch_size, cache=self._crops)
        return self._top

    @property
    def views(self) -> tuple[PatchEmbeddings, ...]:
        if self._views is None:
            obs, cfg = self.view_obs, self._cfg
            p, s = cfg.view_patch_size or cfg.patch_size, cfg.view_stride or cfg.stride
            for view in obs.views:
                check_depth(view)  # fail before spending time on the encoder
            self._views = tuple(embed_images(self._backend, [v.rgb for v in obs.views], p, s, cfg.batch_size,
                                             used_view_pixels(obs), cfg.unpatchify, self._crops))
        return self._views

    @property
    def merged_index(self) -> np.ndarray:
        """(Hg, Wg) ``multiview.merged_index`` of the views Eq. 1 runs on (the "highest" merge)."""
        if self._merged is None:
            self._merged = merged_index(self.view_obs)
        return self._merged


VIEW_ORDER = ("front", "left", "right")
"""The rig's camera views in the order a smaller rig keeps them: the front view first (the paper's
ablation study, Table V: of the single views, the front one, facing the robot across the table,
worked best)."""


def first_views(n: int) -> tuple[str, ...] | None:
    """``RelevancyConfig.view_names`` for relevancy from the first ``n`` of ``VIEW_ORDER``; None (all
    views, the default config) for all three."""
    if not 1 <= n <= len(VIEW_ORDER):
        raise InputError(f"views must be 1 to {len(VIEW_ORDER)} (of {', '.join(VIEW_ORDER)}), got {n}")
    return None if n == len(VIEW_ORDER) else VIEW_ORDER[:n]


def select_views(obs: Observation, names: tuple[str, ...] | None) -> Observation:
    """The observation restricted to the named camera views (same top-down maps); all if None."""
    if names is None:
        return obs
    have = [v.camera.name for v in obs.views]
    missing = [n for n in names if n not in have]
    if missing:
        raise InputError(f"views {missing} not in the observation; it has {have}")
    keep = [have.index(n) for n in names]
    indices = None if obs.view_indices is None else tuple(obs.view_indices[i] for i in keep)
    return Observation(tuple(obs.views[i] for i in keep), obs.top_down, indices)


class RelevancyExtractor:
    """Holds a CLIP backend, a config and optionally a crop database; see the module docstring."""

    def __init__(self, backend, config: RelevancyConfig | None = None, database: CropDatabase | None = None):
        self.backend = backend
        self.config = config or RelevancyConfig()
        if database is not None and database.backend != backend.name:
            raise InputError(f"crop database built with {database.backend!r}, extractor uses {backend.name!r}")
        self.database = database
        self._patches: OrderedDict[int, tuple[Observation, ObservationPatches]] = OrderedDict()
        self._crops: CropCache | None = None  # set inside ``episode()``
        self._text: dict[str, np.ndarray] = {}

    # -- cached embeddings ---------------------------------------------------------------------
    def patch_embeddings(self, obs: Observation) -> ObservationPatches:
        """E_patch of the observation (top-down image, camera views; each lazily), cached per observation."""
        key = id(obs)
        hit = self._patches.get(key)
        if hit is not None and hit[0] is obs:  # identity check: ids are reused after garbage collection
            self._patches.move_to_end(key)
            return hit[1]
        result = ObservationPatches(obs, self.backend, self.config, self._crops)
        self._patches[key] = (obs, result)
        while len(self._patches) > max(1, self.config.cache_size):
            self._patches.popitem(last=False)
        return result

    @contextmanager
    def episode(self):
        """Share crop embeddings among the observations of one episode: inside the ``with``, a crop
        already encoded, pixel for pixel, is not encoded again (``textual.CropCache``). An episode's observations repeat
        most crops (the table, what did not move): in a towers-of-hanoi-seq val episode the first has
        427 distinct crops and each later one 168-243 not met before. Scoped to an episode so that its
        maps never depend on the episodes a process ran before it (scores stay independent of
        ``--workers``); within it they can differ from a fresh extractor's only by the image tower's
        rounding at another batch size (~1e-7)."""
        outer, self._crops = self._crops, {}
        try:
            yield self
        finally:
            self._crops = outer

    def patch_features(self, obs: Observation) -> np.ndarray:
        """(D, m, n) float32 top-down patch-embedding grid."""
        return self.patch_embeddings(obs).top_down.features()

    def dense_features(self, obs: Observation) -> np.ndarray:
        """(D, H, W) float32: the top-down patch embeddings E_patch spread to the grid's pixels by
        inverse patchification P^-1 (bilinear), the dense input of a CLIPort-style model."""
        patches = self.patch_embeddings(obs).top_down
        return unpatchify(patches.features(), patches.grid, "bilinear")

    def text_embedding(self, phrase: str) -> np.ndarray:
        """E_l (D,) of one phrase, cached; warns when the backend does not know a word."""
        if phrase not in self._text:
            self._text[phrase] = encode_phrases(self.backend, [phrase], warn_unknown=False)[0]
        warn_unknown_words(self.backend, phrase)  # on every call, not only the first (cache)
        return self._text[phrase]

    # -- the three maps ------------------------------------------------------------------------
    def textual_raw(self, obs: Observation, phrase: str, multi_view: bool | None = None) -> np.ndarray:
        """Eq. 1 before normalisation on the top-down grid: (H, W) cosine (NaN where no view sees,
        after hole filling). multi_view: override the config (both share the cached embeddings)."""
        patches, e_l = self.patch_embeddings(obs), self.text_embedding(phrase)
        mode = self.config.unpatchify
        if not (self.config.multi_view if multi_view is None else multi_view):
            return textual_relevancy(patches.top_down, e_l, mode)  # Eq. 1 on o, the ablation
        per_view = [textual_relevancy(pv, e_l, mode) for pv in patches.views]  # Eq. 1 on each o^n: V (H_v, W_v)
        # lift every view's pixels to world points, merge, project top-down (Fig. 2b)
        merge = self.config.view_merge
        index = patches.merged_index if merge == "highest" else None
        return fill_holes(fuse_views(patches.view_obs, per_view, merge, index=index), self.config.fill_holes)

    def textual_map(self, obs: Observation, phrase: str, multi_view: bool | None = None) -> np.ndarray:
        """R_text: (H, W) float32 in [0, 1]."""
        multi = self.config.multi_view if multi_view is None else multi_view
        return self._normalise_textual(self.textual_raw(obs, phrase, multi), multi)

    def _normalise_textual(self, raw: np.ndarray, multi: bool) -> np.ndarray:
        # smoothing corrects the multi-view projection's offsets only (single view: no offsets, and
        # measured it drew the pick peak to larger blobs: val 75 % -> 25 %)
        return normalize_map(smooth_map(raw, self.config.smooth_sigma) if multi else raw)

    def visual_map(self, obs: Observation, phrase: str) -> tuple[np.ndarray | None, Retrieval | None]:
        """R_visual (Eqs. 2-3): ((H, W) in [0, 1], the retrieval) or (None, None) on a miss."""
        if not self.config.use_visual or self.database is None:
            return None, None
        tau = self.config.retrieval_threshold
        hit = query_crop(self.database, self.text_embedding(phrase), retrieval_threshold(self.backend) if tau is None else tau)
        if hit is None:
            return None, None
        crop_emb = self.database.image_embeddings[hit.index]  # E_crop of the Eq. 2 winner
        # Eq. 3 on the top-down image o
        raw = visual_relevancy(self.patch_embeddings(obs).top_down, crop_emb, self.config.unpatchify)
        return normalize_map(raw), hit

    def phrase_maps(self, obs: Observation, phrase: str, multi_view: bool | None = None) -> PhraseMaps:
        """Textual, visual and fused maps of one phrase (multi_view: override the config)."""
        multi = self.config.multi_view if multi_view is None else multi_view
        raw = self.textual_raw(obs, phrase, multi)
        textual = self._normalise_textual(raw, multi)
        visual, hit = self.visual_map(obs, phrase)
        fused = fuse_relevancy(textual, visual, self.config.text_visual_ratio)  # w R_text + (1 - w) R_visual
        peak = float(np.nanmax(raw)) if np.isfinite(raw).any() else float("nan")
        return PhraseMaps(phrase, textual, visual, fused, hit, peak)

    def maps(self, obs: Observation, pick_phrase: str, place_phrase: str) -> RelevancyMaps:
        """R^p and R^q for one observation (see RelevancyMaps)."""
        return RelevancyMaps(self.phrase_maps(obs, pick_phrase), self.phrase_maps(obs, place_phrase))

    def maps_for_instruction(self, obs: Observation, instruction: str, task: str | None = None) -> RelevancyMaps:
        """Parse the instruction (``language.parse_instruction``), then ``maps``."""
        goals = parse_instruction(instruction, task)
        return self.maps(obs, goals.pick, goals.place)

