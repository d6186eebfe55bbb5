"""Image-caption pairs for tiny-sim, cut from the kit's own simulator renders.

Pipeline (every step seeded by one ``np.random.Generator``):

1. ``random_scene``: 4-10 objects of the kinds in ``OBJECT_KINDS`` (data-driven: a new task adds
   its object kinds there and retrains) in any of the 11 benchmark colours, some blocks resting in
   bowls, random yaw; rendered by ``gem_lite.sim`` (three RealSense views + fused top-down map).
2. ``cut_contexts``: for every object visible in a source image (the top-down colormap or one of
   the views), a square *context* window around it at native resolution, zero-padded at borders,
   plus a few windows of bare table. Neighbouring objects stay in the window as distractors.
3. ``sample_batch``: a jittered square crop of a context (either object-relative, 0.7-2.6 x the
   object's extent, or the relevancy extractor's fixed pixel size p), a flip and 90-degree turns,
   a caption from ``TEMPLATES``, all resized to the model input like ``ClipBackend.preprocess``.

Shapes: context (S, S, 3) uint8 with the object centred, S = max(3.5 x extent, 80) px;
batch images (B, 3, S, S) float32 (S = the config's image_size) (normalised), class ids (B,) int64 where class
``k = colour_index * len(OBJECT_KINDS) + kind_index`` and ``EMPTY_CLASS`` = bare table.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from ..sim.colors import COLORS, EVAL_COLORS, TRAIN_COLORS


@dataclass(frozen=True)
class ObjectKind:
    """One object kind the tasks use. builder: name of the ``gem_lite.sim.assets`` function that
    adds it (client, rgba, position, yaw); radius: footprint radius (m) for non-overlapping
    placement; z: centre height on the table (m)."""

    name: str
    plural: str
    builder: str
    radius: float
    z: float


OBJECT_KINDS: tuple[ObjectKind, ...] = (  # put-block-in-bowl; later tasks append their objects
    ObjectKind("block", "blocks", "add_block", 0.029, 0.02),
    ObjectKind("bowl", "bowls", "add_bowl", 0.062, 0.0),
)
COLOR_NAMES: tuple[str, ...] = tuple(COLORS)
UNSEEN_COLORS: tuple[str, ...] = tuple(c for c in EVAL_COLORS if c not in TRAIN_COLORS)
"""Colours the robot demos never show (orange, purple, pink, white); tiny-sim still learns them."""

TEMPLATES: tuple[str, ...] = (
    "a {c} {o}", "the {c} {o}", "{c} {o}", "a photo of a {c} {o}", "the {c} {os}", "{c} {os}",
    "pick up the {c} {o}", "put the {c} {os}", "in a {c} {o}", "the {o} that is {c}",
)
EMPTY_CAPTIONS: tuple[str, ...] = ("the table", "an empty table", "empty space", "the empty table")
EVAL_TEMPLATE = "a {c} {o}"
N_CLASSES = len(COLOR_NAMES) * len(OBJECT_KINDS)
EMPTY_CLASS = N_CLASSES
SOURCES = ("top_down", "front", "left", "right")
"""Source index 0 is the fused top-down colormap; 1-3 the camera views."""


def class_id(colour: str, kind: str) -> int:
    """(colour name, kind name) -> class k = colour_index * n_kinds + kind_index."""
    names = [k.name for k in OBJECT_KINDS]
    return COLOR_NAMES.index(colour) * len(OBJECT_KINDS) + names.index(kind)


def class_name(k: int) -> tuple[str, str]:
    """Class id -> (colour, kind); the empty class -> ("", "table")."""
    if k == EMPTY_CLASS:
        return "", "table"
    return COLOR_NAMES[k // len(OBJECT_KINDS)], OBJECT_KINDS[k % len(OBJECT_KINDS)].name


def caption(k: int, rng: np.random.Generator) -> str:
    """A random caption of class ``k`` from ``TEMPLATES`` (or ``EMPTY_CAPTIONS``)."""
    if k == EMPTY_CLASS:
        return EMPTY_CAPTIONS[rng.integers(len(EMPTY_CAPTIONS))]
    colour, kind = class_name(k)
    obj = OBJECT_KINDS[k % len(OBJECT_KINDS)]
    return TEMPLATES[rng.integers(len(TEMPLATES))].format(c=colour, o=kind, os=obj.plural)


def vocabulary() -> list[str]:
    """Every word that can appear in a training caption (sorted)."""
    from .tiny_clip import words

    out = set()
    for t in TEMPLATES + EMPTY_CAPTIONS:
        for c in COLOR_NAMES:
            for o in OBJECT_KINDS:
                out.update(words(t.format(c=c, o=o.name, os=o.plural)))
    return sorted(out)


def eval_prompts() -> list[str]:
    """The N_CLASSES zero-shot prompts "a {colour} {kind}" in class order."""
    return [EVAL_TEMPLATE.format(c=c, o=o) for c, o in map(class_name, range(N_CLASSES))]


@dataclass(frozen=True)
class SceneObject:
    """An object to place: kind index, colour name, world position (3,) m, yaw rad."""

    kind: int
    colour: str
    position: tuple[float, float, float]
    yaw: float


@dataclass(frozen=True)
class SceneConfig:
    """Random pretraining scenes. n_objects: inclusive range. in_bowl: chance a block rests in a bowl.
    margin: m kept free from the workspace border."""

    n_objects: tuple[int, int] = (4, 10)
    in_bowl: float = 0.15
    margin: float = 0.04
    max_tries: int = 200


def random_scene(rng: np.random.Generator, cfg: SceneConfig = SceneConfig()) -> list[SceneObject]:
    """Non-overlapping objects on the workspace x in [0.25, 0.75], y in [-0.5, 0.5]."""
    n = int(rng.integers(cfg.n_objects[0], cfg.n_objects[1] + 1))
    placed: list[SceneObject] = []
    for _ in range(n):
        kind = int(rng.integers(len(OBJECT_KINDS)))
        obj, colour = OBJECT_KINDS[kind], COLOR_NAMES[rng.integers(len(COLOR_NAMES))]
        bowls = [o for o in placed if OBJECT_KINDS[o.kind].name == "bowl"]
        if obj.name == "block" and bowls and rng.random() < cfg.in_bowl:
            bowl = bowls[rng.integers(len(bowls))]
            if not any(OBJECT_KINDS[o.kind].name == "block" and np.hypot(o.position[0] - bowl.position[0],
                       o.position[1] - bowl.position[1]) < 0.03 for o in placed):
                xy = np.asarray(bowl.position[:2]) + rng.uniform(-0.015, 0.015, 2)
                placed.append(SceneObject(kind, colour, (float(xy[0]), float(xy[1]), obj.z + 0.004),
                                          float(rng.uniform(0, 2 * np.pi))))
                continue
        for _ in range(cfg.max_tries):
            m = cfg.margin + obj.radius
            xy = rng.uniform([0.25 + m, -0.5 + m], [0.75 - m, 0.5 - m])
            if all(np.hypot(*(xy - o.position[:2])) > obj.radius + OBJECT_KINDS[o.kind].radius + 0.005
                   for o in placed if o.position[2] <= OBJECT_KINDS[o.kind].z):
                placed.append(SceneObject(kind, colour, (float(xy[0]), float(xy[1]), obj.z),
                                          float(rng.uniform(0, 2 * np.pi))))
                break
    return placed


@dataclass
class ContextPool:
    """Context windows cut from rendered scenes.

    images: list of (S_i, S_i, 3) uint8, the object centred. classes: (N,) int64.
    extent: (N,) float32 object extent in px (0 for table windows). source: (N,) int8 index in
    SOURCES. scene: (N,) int32 scene index (for held-out splits by scene).
    """

    images: list
    classes: np.ndarray
    extent: np.ndarray
    source: np.ndarray
    scene: np.ndarray

    def __len__(self) -> int:
        return len(self.images)

    @staticmethod
    def concat(pools: list["ContextPool"]) -> "ContextPool":
        return ContextPool(sum((q.images for q in pools), []),
                           *(np.concatenate([getattr(q, f) for q in pools])
                             for f in ("classes", "extent", "source", "scene")))


def _window(image: np.ndarray, cy: float, cx: float, side: int) -> np.ndarray:
    """(side, side, 3) square of ``image`` centred at (cy, cx), zero outside the image."""
    h, w = image.shape[:2]
    top, left = int(round(cy - side / 2)), int(round(cx - side / 2))
    out = np.zeros((side, side, 3), np.uint8)
    r0, c0 = max(top, 0), max(left, 0)
    r1, c1 = min(top + side, h), min(left + side, w)
    if r1 > r0 and c1 > c0:
        out[r0 - top:r1 - top, c0 - left:c1 - left] = image[r0:r1, c0:c1]
    return out


def cut_contexts(image: np.ndarray, segmentation: np.ndarray, labels: dict[int, int], source: int,
                 scene: int, rng: np.random.Generator, min_area: int = 12, n_empty: int = 2,
                 context_scale: float = 3.5, min_side: int = 80) -> ContextPool:
    """Context windows of one source image.

    image: (H, W, 3) uint8. segmentation: (H, W) int body id (-1 none). labels: body id -> class.
    Objects with fewer than ``min_area`` visible pixels are skipped (occluded or out of view).
    """
    imgs, classes, extents = [], [], []
    for body, k in labels.items():
        rows, cols = np.nonzero(segmentation == body)
        if rows.size < min_area:
            continue
        extent = float(max(rows.max() - rows.min(), cols.max() - cols.min()) + 1)
        side = int(max(np.ceil(context_scale * extent), min_side))
        imgs.append(_window(image, (rows.min() + rows.max()) / 2, (cols.min() + cols.max()) / 2, side))
        classes.append(k)
        extents.append(extent)
    objects = np.isin(segmentation, list(labels))
    h, w = segmentation.shape
    for _ in range(n_empty * 10):  # bare-table windows: no object pixel inside
        if sum(c == EMPTY_CLASS for c in classes) >= n_empty:
            break
        cy, cx = rng.uniform(min_side / 2, [h - min_side / 2, w - min_side / 2])
        win = objects[int(cy - min_side / 2):int(cy + min_side / 2), int(cx - min_side / 2):int(cx + min_side / 2)]
        if not win.any():
            imgs.append(_window(image, cy, cx, min_side))
            classes.append(EMPTY_CLASS)
            extents.append(0.0)
    n = len(imgs)
    return ContextPool(imgs, np.asarray(classes, np.int64), np.asarray(extents, np.float32),
                       np.full(n, source, np.int8), np.full(n, scene, np.int32))


@dataclass(frozen=True)
class CropConfig:
    """How training crops are cut from a context.

    relative: (lo, hi) crop side as a multiple of the object extent. fixed_px: per source, the
    extractor's patch size p (top-down 32, views 24), used with probability ``p_fixed`` and scaled
    by U(0.8, 1.25). jitter: max offset of the object centre from the crop centre, as a fraction
    of the crop side.
    """

    relative: tuple[float, float] = (0.7, 2.6)
    fixed_px: tuple[int, int, int, int] = (32, 24, 24, 24)
    p_fixed: float = 0.5
    jitter: float = 0.3
    p_empty: float = 0.08


def crop_box(side_ctx: int, extent: float, source: int, rng: np.random.Generator,
             cfg: CropConfig = CropConfig()) -> tuple[int, int, int]:
    """(top, left, side) of a jittered square crop inside a context of side ``side_ctx``."""
    if extent <= 0:  # table window: any sub-square
        side = int(rng.integers(16, side_ctx + 1))
    elif rng.random() < cfg.p_fixed:
        side = int(round(cfg.fixed_px[source] * rng.uniform(0.8, 1.25)))
    else:
        side = int(round(extent * rng.uniform(*cfg.relative)))
    side = int(np.clip(side, 6, side_ctx))
    centre = side_ctx / 2 + rng.uniform(-cfg.jitter, cfg.jitter, 2) * side
    top, left = np.clip(np.round(centre - side / 2).astype(int), 0, side_ctx - side)
    return int(top), int(left), side


def resize_crops(crops: list[np.ndarray], size: int, mean, std) -> torch.Tensor:
    """List of (h, w, 3) uint8 -> (N, 3, size, size) normalised float32, as ClipBackend.preprocess."""
    out = []
    for c in crops:
        x = torch.from_numpy(np.ascontiguousarray(c)).permute(2, 0, 1)[None].float() / 255.0
        out.append(F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=True))
    x = torch.cat(out)
    return (x - torch.tensor(mean).view(1, 3, 1, 1)) / torch.tensor(std).view(1, 3, 1, 1)


def sample_batch(pool: ContextPool, rng: np.random.Generator, batch_size: int, image_size: int,
                 mean, std, cfg: CropConfig = CropConfig()) -> tuple[torch.Tensor, list[str], torch.Tensor]:
    """One training batch: (B, 3, S, S) images, B captions, (B,) class ids.

    Object classes are drawn uniformly (then a random context of that class), the table class with
    probability ``cfg.p_empty``; crops get a random flip and 90-degree turn.
    """
    by_class = [np.flatnonzero(pool.classes == k) for k in range(N_CLASSES + 1)]
    present = [k for k in range(N_CLASSES) if by_class[k].size]
    crops, captions, ks = [], [], []
    for _ in range(batch_size):
        k = EMPTY_CLASS if (rng.random() < cfg.p_empty and by_class[EMPTY_CLASS].size) \
            else present[rng.integers(len(present))]
        i = by_class[k][rng.integers(by_class[k].size)]
        img = pool.images[i]
        top, left, side = crop_box(img.shape[0], float(pool.extent[i]), int(pool.source[i]), rng, cfg)
        crop = img[top:top + side, left:left + side]
        if rng.random() < 0.5:
            crop = crop[:, ::-1]
        crops.append(np.rot90(crop, int(rng.integers(4))))
        captions.append(caption(k, rng))
        ks.append(k)
    return resize_crops(crops, image_size, mean, std), captions, torch.as_tensor(ks)


def eval_crops(pool: ContextPool, seed: int = 0, cfg: CropConfig = CropConfig()) -> tuple[list, np.ndarray]:
    """One fixed-seed jittered crop per object context (table windows skipped): (crops, classes)."""
    rng = np.random.default_rng(seed)
    crops, ks = [], []
    for i, img in enumerate(pool.images):
        if pool.classes[i] == EMPTY_CLASS:
            continue
        top, left, side = crop_box(img.shape[0], float(pool.extent[i]), int(pool.source[i]), rng, cfg)
        crops.append(img[top:top + side, left:left + side])
        ks.append(int(pool.classes[i]))
    return crops, np.asarray(ks, np.int64)
