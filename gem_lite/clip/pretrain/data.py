"""Image-caption pairs for tiny-sim, cut from the kit's own simulator renders.

Pipeline (every step seeded by one ``np.random.Generator``):

1. ``random_scene``: 4-10 objects of the kinds in ``OBJECT_KINDS`` (data-driven: a new task adds
   its object kinds there and retrains) in any of their labels (the 11 benchmark colours, or the
   stands' fixed brown shades), some blocks resting in bowls, random yaw; built by the
   ``pretrain.objects`` adapters and rendered by ``gem_lite.sim`` (three RealSense views + fused
   top-down map). Part kinds (the mug handle) are regions of their whole objects.
2. ``cut_contexts``: for every object visible in a source image (the top-down colormap or one of
   the views), a square *context* window around it at native resolution, zero-padded at borders,
   plus a few windows of bare table. Neighbouring objects stay in the window as distractors.
3. ``sample_batch``: a jittered square crop of a context (either object-relative, 0.7-2.6 x the
   object's extent, or the relevancy extractor's fixed pixel size p), a flip and 90-degree turns
   (or, ``CropConfig.rotate``, any angle; ``brightness``: a lighting scale), one caption (or
   ``BatchConfig.n_captions``) from its kind's templates, all resized to the model input like
   ``ClipBackend.preprocess``. ``BatchConfig`` also balances the kinds and puts lookalike kinds
   (``LOOKALIKES``) side by side in a batch, as each other's negatives.

Shapes: context (S, S, 3) uint8 with the object centred, S = max(3.5 x extent, 80) px;
batch images (B, 3, S, S) float32 (S = the config's image_size) (normalised), class ids (B,) int64:
class k is ``CLASSES[k]`` = (label, kind index), every label of every kind in ``OBJECT_KINDS``
order, and ``EMPTY_CLASS`` = bare table.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from ...config import ConfigBase
from ...errors import InputError
from ...sim.assets import HANOI_TILE_HEIGHT, MUG_RADIUS, RING_THICKNESS
from ...sim.colors import BROWNS, COLORS, EVAL_COLORS, TRAIN_COLORS, rgba
from ...sim.shapes import SHAPE_NAMES
from . import objects as B


@dataclass(frozen=True)
class ObjectKind:
    """One object kind the tasks name, as data.

    name / plural: the noun the instructions use ({o} / {os} in templates). builder: a
    ``pretrain.objects`` builder ``(client, rgba, position, yaw, rng) -> body ids``; None for a
    *part* kind. radius: footprint radius (m) for non-overlapping placement. labels: the words
    that tell this kind's classes apart ({c}): the 11 colours, fixed brown shades, or one label.
    templates: its captions; a template without "{c}" names the kind only, so it is a correct
    caption of every class of the kind (the loss treats it so). eval_template: the zero-shot
    prompt of each class. weight: relative share of training crops and scene objects.
    part_of / part_min_x: a part kind is the region of every ``part_of`` object whose points lie
    beyond ``part_min_x`` (m) along the object frame's +x (the mug's handle).
    """

    name: str
    plural: str
    builder: Callable | None
    radius: float
    labels: tuple[str, ...] = tuple(COLORS)
    templates: tuple[str, ...] = ()
    eval_template: str = "a {c} {o}"
    weight: float = 1.0
    part_of: str | None = None
    part_min_x: float = 0.0


COLOR_NAMES: tuple[str, ...] = tuple(COLORS)
UNSEEN_COLORS: tuple[str, ...] = tuple(c for c in EVAL_COLORS if c not in TRAIN_COLORS)
"""Colours the robot demos never show (orange, purple, pink, white); tiny-sim still learns them."""

TEMPLATES: tuple[str, ...] = (
    "a {c} {o}", "the {c} {o}", "{c} {o}", "a photo of a {c} {o}", "the {c} {os}", "{c} {os}",
    "pick up the {c} {o}", "put the {c} {os}", "in a {c} {o}", "the {o} that is {c}",
)
"""The generic colour-and-noun captions (put-block-in-bowl's; every coloured kind uses most)."""
SHAPE_TEMPLATES: tuple[str, ...] = TEMPLATES[:6] + ("put the {c} {o}", "{o}", "the {o}", "pack the {o}")
SHADES: dict[str, tuple[float, float, float]] = {  # shade label -> RGB 0-1 (stands are always brown)
    "lightest brown": BROWNS["lightbrown"], "middle brown": BROWNS["brown"], "darkest brown": BROWNS["darkbrown"],
    "lighter brown side": BROWNS["lightbrown"], "middle of the stand": BROWNS["brown"],
    "darker brown side": BROWNS["darkbrown"],
}
ROPE_PATHS = ("front left tip to front right tip", "back right corner to back left corner",
              "front right tip to back right corner", "back left corner to front left tip")
"""align-rope's place phrases name the square's corners and tips: spatial words tiny-sim cannot
ground from randomly turned crops; captions of the rope teach it only that they go with a rope."""

OBJECT_KINDS: tuple[ObjectKind, ...] = (
    ObjectKind("block", "blocks", B.block, 0.035, templates=TEMPLATES + (
        "the {c} and {c2} blocks", "{c} and {c2} block", "pack all the {c} blocks", "put the {c} block on"),
        weight=2.0),
    ObjectKind("bowl", "bowls", B.bowl, 0.062, templates=TEMPLATES, weight=2.0),
    ObjectKind("ring", "rings", B.ring, 0.045, templates=TEMPLATES[:6] + ("move the {c} ring", "put the {c} ring",
                                                                           "the ring", "pack the ring")),
    ObjectKind("square", "squares", B.square, 0.085, templates=TEMPLATES[:6] + (
        "into the {c} square", "the {c} zone", "push the blocks into the {c} square", "the square")),
    ObjectKind("mug", "mugs", B.mug, 0.058, templates=TEMPLATES[:7] + ("pick the {c} mug",)),
    ObjectKind("mug handle", "mug handles", None, 0.0, templates=(
        "the {c} mug handle", "the handle of the {c} mug", "{c} mug handle", "pick the {c} mug by its handle",
        "the {c} handle", "a {c} handle"), eval_template="the {c} mug handle", part_of="mug",
        part_min_x=MUG_RADIUS + 0.002),
    ObjectKind("box", "boxes", B.box, 0.12, templates=TEMPLATES[:6] + (
        "place it in the {c} box", "pack all the blocks into the {c} box", "into the {c} box", "pack it in the {c} box")),
    ObjectKind("pile", "piles", B.pile, 0.045, templates=(
        "a pile of {c} blocks", "the pile of {c} blocks", "push the pile of {c} blocks", "{c} pile",
        "small {c} blocks", "the {c} pile")),
    ObjectKind("rope", "ropes", B.rope, 0.13, labels=("red",), templates=(
        "the rope", "a rope", "rope", "the red rope", "align the rope") + tuple(
        f"align the rope from {path}" for path in ROPE_PATHS), eval_template="the rope"),
    ObjectKind("stand tile", "stand tiles", B.stand_tile, 0.036, labels=("lightest brown", "middle brown",
                                                                          "darkest brown"), templates=(
        "the {c} block", "{c} block", "put the block on the {c} block", "a {c} block"), eval_template="the {c} block"),
    ObjectKind("hanoi side", "hanoi sides", B.hanoi_side, 0.085, labels=tuple(SHADES)[3:], templates=(
        "the {c}", "{c}", "move the ring to the {c}", "a photo of the {c}"), eval_template="the {c}"),
) + tuple(ObjectKind(name, name + "s", B.kitting_shape(i), 0.043, templates=SHAPE_TEMPLATES, weight=0.3)
          for i, name in enumerate(SHAPE_NAMES) if name not in ("ring", "square")) + tuple(
    ObjectKind(f"{name} hole", f"{name} holes", B.kit_hole(i), 0.071, labels=("",), templates=(
        "the {o}", "a {o}", "{o}", "the {o} in the kit", "the top {o}", "the bottom {o}", "the left {o}",
        "the right {o}"), eval_template="the {o}", weight=0.1)
    for i, name in enumerate(SHAPE_NAMES))
"""Every object of the registered tasks (``gem_lite.sim.tasks``). "ring" and "square" are one kind
each for the Hanoi disk / zone outline and the kitting shape of that name, as the instructions use
one word for both; the 20 kit holes are uncoloured."""

LOOKALIKES: tuple[tuple[str, ...], ...] = (
    ("block", "square", "stand tile", "box", "rectangle", "pile", "hanoi side"),
    ("ring", "circle", "bowl", "ring hole", "circle hole", "hexagon", "flower"),
    ("mug", "mug handle", "bowl"),
) + tuple((name, f"{name} hole") for name in SHAPE_NAMES) + (
    tuple(n for name in SHAPE_NAMES if name.startswith("letter") for n in (name, f"{name} hole")),
    tuple(n for name in SHAPE_NAMES if not name.startswith("letter") for n in (f"{name} hole",)),
)
"""Groups of kinds with similar footprints (block / square / tile / box seen from above; a shape
and its hole; the letters; the holes of one kit): a lookalike batch draws from these side by side."""

CLASSES: tuple[tuple[str, int], ...] = tuple((label, k) for k, kind in enumerate(OBJECT_KINDS) for label in kind.labels)
"""Class k = (label, kind index): every (colour or shade, kind) pair a caption can name."""
EMPTY_CAPTIONS: tuple[str, ...] = ("the table", "an empty table", "empty space", "the empty table")
N_CLASSES = len(CLASSES)
EMPTY_CLASS = N_CLASSES
CLASS_KIND = np.array([k for _, k in CLASSES] + [-1], np.int64)
"""(N_CLASSES + 1,) kind index of each class; -1 for the table."""
CLASS_COLOUR = np.array([COLOR_NAMES.index(c) if c in COLORS else -1 for c, _ in CLASSES] + [-1], np.int64)
"""(N_CLASSES + 1,) palette index of each class's colour; -1 for shades, single-label kinds and the table."""
_CLASS_INDEX = {(label, OBJECT_KINDS[k].name): i for i, (label, k) in enumerate(CLASSES)}
SOURCES = ("top_down", "front", "left", "right")
"""Source index 0 is the fused top-down colormap; 1-3 the camera views."""


def kind_index(name: str) -> int:
    """Kind name -> index in OBJECT_KINDS."""
    return [k.name for k in OBJECT_KINDS].index(name)


def lookalike_kinds(kind: int) -> tuple[int, ...]:
    """Indices of the other kinds that share a ``LOOKALIKES`` group with kind index ``kind`` (sorted)."""
    name = OBJECT_KINDS[kind].name
    names = {n for group in LOOKALIKES if name in group for n in group} - {name}
    return tuple(sorted(kind_index(n) for n in names))


def class_id(label: str, kind: str) -> int:
    """(colour or shade label, kind name) -> class id."""
    return _CLASS_INDEX[(label, kind)]


def class_name(k: int) -> tuple[str, str]:
    """Class id -> (label, kind name); the empty class -> ("", "table")."""
    if k == EMPTY_CLASS:
        return "", "table"
    label, kind = CLASSES[k]
    return label, OBJECT_KINDS[kind].name


def label_rgba(label: str) -> tuple[float, float, float, float]:
    """RGBA 0-1 of a class label: a palette colour or a fixed brown shade (grey for the colourless)."""
    if label in COLORS:
        return rgba(label)
    return (*SHADES.get(label, (0.5, 0.5, 0.5)), 1.0)


def _fill(template: str, label: str, kind: ObjectKind, other: str) -> str:
    return template.format(c=label, o=kind.name, os=kind.plural, c2=other)


def caption(k: int, rng: np.random.Generator) -> tuple[str, bool]:
    """A random caption of class ``k`` from its kind's templates (or ``EMPTY_CAPTIONS``), and
    whether it names the kind only (no "{c}": true of every class of that kind)."""
    if k == EMPTY_CLASS:
        return EMPTY_CAPTIONS[rng.integers(len(EMPTY_CAPTIONS))], False
    label, kind = CLASSES[k][0], OBJECT_KINDS[CLASSES[k][1]]
    template = kind.templates[rng.integers(len(kind.templates))]
    other = [c for c in COLOR_NAMES if c != label][rng.integers(len(COLOR_NAMES) - 1)]  # "{c} and {c2} blocks"
    return _fill(template, label, kind, other), "{c}" not in template and len(kind.labels) > 1


def vocabulary() -> list[str]:
    """Every word that can appear in a training caption (sorted)."""
    from ..tiny_clip import words

    out = set(w for t in EMPTY_CAPTIONS for w in words(t))
    for label, k in CLASSES:
        kind = OBJECT_KINDS[k]
        for t in kind.templates:
            for other in (COLOR_NAMES if "{c2}" in t else COLOR_NAMES[:1]):
                out.update(words(_fill(t, label, kind, other)))
    return sorted(out)


def eval_prompts() -> list[str]:
    """The N_CLASSES zero-shot prompts (each kind's ``eval_template``) in class order."""
    return [_fill(OBJECT_KINDS[k].eval_template, label, OBJECT_KINDS[k], "") for label, k in CLASSES]


@dataclass(frozen=True)
class SceneObject:
    """An object to place: kind index, class label (colour or shade), world position (x, y, z0) m
    with z0 the height of its support, yaw rad, the seed of its builder's generator, and the
    builder's ``variant`` ("" for its usual layout; see ``pretrain.objects``)."""

    kind: int
    colour: str
    position: tuple[float, float, float]
    yaw: float
    seed: int = 0
    variant: str = ""


@dataclass(frozen=True)
class SceneConfig(ConfigBase):
    """Random pretraining scenes. n_objects: inclusive range. in_bowl: chance a block rests in a bowl.
    margin: m kept free from the workspace border. balance: kinds are drawn with weight
    ``ObjectKind.weight ** (1 - balance)``: 0 keeps the weights, 1 draws every kind equally often
    (more shapes and kit holes to learn from). rope_heap: chance a rope lies piled up, as at the
    start of align-rope, instead of along an arc. on_rod: chance a ring is threaded on the rod of a
    Hanoi side already in the scene (stacked on the rings there), as in towers-of-hanoi-seq; rare in
    practice, as few rings are drawn after a side (3 of the 51 rings of v4's 200 training scenes).
    tower: chance a Hanoi side, as it is placed, gets a tower of 1-3 disks of distinct colours on its
    rod, the larger below, as towers-of-hanoi-seq stacks them (a ring's crop then holds the rims of
    the rings under it). rope_heap and on_rod are 0 before v4, tower before v5; at 0 they draw
    nothing, so the earlier recipes' scenes are unchanged.
    kind_weights: (kind name, weight) pairs that replace those kinds' ``ObjectKind.weight`` here
    (see ``kind_weights``); empty in every bundled recipe."""

    n_objects: tuple[int, int] = (4, 10)
    in_bowl: float = 0.15
    margin: float = 0.04
    max_tries: int = 200
    balance: float = 0.0
    rope_heap: float = 0.0
    on_rod: float = 0.0
    tower: float = 0.0
    kind_weights: tuple[tuple[str, float], ...] = ()


BOWL_LIFT = 0.004  # m: a block in a bowl rests on the bowl's floor


def _in_bowl(rng: np.random.Generator, placed: list[SceneObject]) -> np.ndarray | None:
    """xy (2,) in a random bowl that holds no block yet, or None."""
    bowl, block = kind_index("bowl"), kind_index("block")
    bowls = [o for o in placed if o.kind == bowl]
    if not bowls:
        return None
    b = bowls[rng.integers(len(bowls))]
    if any(o.kind == block and np.hypot(o.position[0] - b.position[0], o.position[1] - b.position[1]) < 0.03
           for o in placed):
        return None
    return np.asarray(b.position[:2]) + rng.uniform(-0.015, 0.015, 2)


def _on_rod(rng: np.random.Generator, placed: list[SceneObject]) -> tuple[float, float, float] | None:
    """(x, y, z0) on the rod of a random Hanoi side in ``placed``, above the rings already there
    (at most three), or None."""
    side, ring = kind_index("hanoi side"), kind_index("ring")
    sides = [o for o in placed if o.kind == side]
    if not sides:
        return None
    s = sides[rng.integers(len(sides))]
    stacked = sum(o.kind == ring and o.position[:2] == s.position[:2] for o in placed)
    if stacked >= 3:
        return None
    return s.position[0], s.position[1], HANOI_TILE_HEIGHT + stacked * RING_THICKNESS  # on the tile


def _tower(rng: np.random.Generator, side: SceneObject) -> list[SceneObject]:
    """1-3 disks of distinct colours threaded on ``side``'s rod, smaller on larger (``SceneConfig.tower``)."""
    ring = kind_index("ring")
    n = int(rng.integers(1, 4))
    sizes = sorted(rng.choice(3, n, replace=False).tolist(), reverse=True)  # the largest at the bottom
    labels = rng.choice(OBJECT_KINDS[ring].labels, n, replace=False)
    x, y = side.position[:2]
    return [SceneObject(ring, str(c), (x, y, HANOI_TILE_HEIGHT + i * RING_THICKNESS), float(rng.uniform(0, 2 * np.pi)),
                        int(rng.integers(2 ** 31)), f"disk {k}") for i, (k, c) in enumerate(zip(sizes, labels))]


def kind_weights(kinds: list[int], overrides: tuple[tuple[str, float], ...], balance: float) -> np.ndarray:
    """(len(kinds),) sampling weights: ``ObjectKind.weight``, or the override named for that kind,
    to the power 1 - balance (unnormalised)."""
    named = dict(overrides)
    unknown = set(named) - {k.name for k in OBJECT_KINDS}
    if unknown:
        raise InputError(f"kind_weights names unknown kinds {sorted(unknown)}; use names of "
                         f"clip.pretrain.data.OBJECT_KINDS: {[k.name for k in OBJECT_KINDS]}")
    return np.array([named.get(OBJECT_KINDS[k].name, OBJECT_KINDS[k].weight) for k in kinds]) ** (1.0 - balance)


def random_scene(rng: np.random.Generator, cfg: SceneConfig = SceneConfig()) -> list[SceneObject]:
    """Non-overlapping objects on the workspace x in [0.25, 0.75], y in [-0.5, 0.5]; kinds drawn by
    ``weight`` (part kinds come with their whole objects), labels uniformly."""
    whole = [i for i, k in enumerate(OBJECT_KINDS) if k.builder is not None]
    weights = kind_weights(whole, cfg.kind_weights, cfg.balance)
    n = int(rng.integers(cfg.n_objects[0], cfg.n_objects[1] + 1))
    placed: list[SceneObject] = []
    for _ in range(n):
        kind = int(whole[rng.choice(len(whole), p=weights / weights.sum())])
        obj = OBJECT_KINDS[kind]
        label, seed = obj.labels[rng.integers(len(obj.labels))], int(rng.integers(2 ** 31))
        if obj.name == "block" and rng.random() < cfg.in_bowl:
            xy = _in_bowl(rng, placed)
            if xy is not None:
                placed.append(SceneObject(kind, label, (float(xy[0]), float(xy[1]), BOWL_LIFT),
                                          float(rng.uniform(0, 2 * np.pi)), seed))
                continue
        if obj.name == "ring" and cfg.on_rod and rng.random() < cfg.on_rod:
            xyz = _on_rod(rng, placed)
            if xyz is not None:
                placed.append(SceneObject(kind, label, xyz, float(rng.uniform(0, 2 * np.pi)), seed, "on rod"))
                continue
        variant = "heap" if obj.name == "rope" and cfg.rope_heap and rng.random() < cfg.rope_heap else ""
        for _ in range(cfg.max_tries):
            m = cfg.margin + obj.radius
            xy = rng.uniform([0.25 + m, -0.5 + m], [0.75 - m, 0.5 - m])
            if all(np.hypot(*(xy - o.position[:2])) > obj.radius + OBJECT_KINDS[o.kind].radius + 0.005
                   for o in placed if o.position[2] == 0.0):
                placed.append(SceneObject(kind, label, (float(xy[0]), float(xy[1]), 0.0),
                                          float(rng.uniform(0, 2 * np.pi)), seed, variant))
                if obj.name == "hanoi side" and cfg.tower and rng.random() < cfg.tower:
                    placed += _tower(rng, placed[-1])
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


def cut_contexts(image: np.ndarray, objects: list[tuple[np.ndarray, int]], source: int, scene: int,
                 rng: np.random.Generator, min_area: int = 12, n_empty: int = 2, context_scale: float = 3.5,
                 min_side: int = 80) -> ContextPool:
    """Context windows of one source image.

    image: (H, W, 3) uint8. objects: [(mask (H, W) bool, class)], one per labelled object or part
    (a mask may span several bodies: a pile, a rope). Objects with fewer than ``min_area`` visible
    pixels are skipped (occluded or out of view). Bare-table windows avoid every object mask.
    """
    imgs, classes, extents = [], [], []
    for mask, k in objects:
        rows, cols = np.nonzero(mask)
        if rows.size < min_area:
            continue
        extent = float(max(rows.max() - rows.min(), cols.max() - cols.min()) + 1)
        side = int(max(np.ceil(context_scale * extent), min_side))
        imgs.append(_window(image, (rows.min() + rows.max()) / 2, (cols.min() + cols.max()) / 2, side))
        classes.append(k)
        extents.append(extent)
    occupied = np.zeros(image.shape[:2], bool)
    for mask, _ in objects:
        occupied |= mask
    h, w = image.shape[:2]
    for _ in range(n_empty * 10):  # bare-table windows: no object pixel inside
        if sum(c == EMPTY_CLASS for c in classes) >= n_empty:
            break
        cy, cx = rng.uniform(min_side / 2, [h - min_side / 2, w - min_side / 2])
        win = occupied[int(cy - min_side / 2):int(cy + min_side / 2), int(cx - min_side / 2):int(cx + min_side / 2)]
        if not win.any():
            imgs.append(_window(image, cy, cx, min_side))
            classes.append(EMPTY_CLASS)
            extents.append(0.0)
    n = len(imgs)
    return ContextPool(imgs, np.asarray(classes, np.int64), np.asarray(extents, np.float32),
                       np.full(n, source, np.int8), np.full(n, scene, np.int32))


@dataclass(frozen=True)
class CropConfig(ConfigBase):
    """How training crops are cut from a context.

    relative: (lo, hi) crop side as a multiple of the object extent. fixed_px: per source, the
    extractor's patch size p (top-down 32, views 24), used with probability ``p_fixed`` and scaled
    by U(0.8, 1.25). jitter: max offset of the object centre from the crop centre, as a fraction
    of the crop side. rotate: turn each crop by a uniform angle (cut from a 1.5 x wider window, so
    the corners hold scene, not padding) instead of a multiple of 90 degrees. brightness: scale
    each crop's RGB by U(1 - b, 1 + b) (lighting; small, as the shades differ by ~20 %).
    """

    relative: tuple[float, float] = (0.7, 2.6)
    fixed_px: tuple[int, int, int, int] = (32, 24, 24, 24)
    p_fixed: float = 0.5
    jitter: float = 0.3
    p_empty: float = 0.08
    rotate: bool = False
    brightness: float = 0.0


@dataclass(frozen=True)
class BatchConfig(ConfigBase):
    """How a batch's samples are drawn.

    balance: kinds drawn with weight ``ObjectKind.weight ** (1 - balance)`` (0: the weights, 1: every
    kind equally). p_lookalike: chance that a sample's kind is drawn from the lookalikes of the
    previous sample's kind (``lookalike_kinds``), so the loss must tell them apart. n_captions:
    captions drawn per crop, each a positive of it (the text side of the batch is B x n_captions).
    kind_weights: (kind name, weight) pairs that replace those kinds' ``ObjectKind.weight`` in the draw.
    """

    balance: float = 0.0
    p_lookalike: float = 0.0
    n_captions: int = 1
    kind_weights: tuple[tuple[str, float], ...] = ()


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


def _resized(crops: list[np.ndarray], size: int) -> torch.Tensor:
    """List of (h, w, 3) uint8 -> (N, 3, size, size) float32 in [0, 1] (bilinear, antialiased)."""
    out = []
    for c in crops:
        x = torch.from_numpy(np.ascontiguousarray(c)).permute(2, 0, 1)[None].float() / 255.0
        out.append(F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=True))
    return torch.cat(out)


def _normalised(x: torch.Tensor, mean, std) -> torch.Tensor:
    return (x - torch.tensor(mean).view(1, 3, 1, 1)) / torch.tensor(std).view(1, 3, 1, 1)


def resize_crops(crops: list[np.ndarray], size: int, mean, std) -> torch.Tensor:
    """List of (h, w, 3) uint8 -> (N, 3, size, size) normalised float32, as ClipBackend.preprocess."""
    return _normalised(_resized(crops, size), mean, std)


ROTATE_MARGIN = 1.5
"""A turned crop is sampled from a window this many times its side (> sqrt 2: no empty corners)."""


def rotate_crops(windows: list[np.ndarray], angles: np.ndarray, size: int, mean, std) -> torch.Tensor:
    """Turned crops: (N,) square uint8 windows, ROTATE_MARGIN x the crop side and centred on it, and
    (N,) angles (rad) -> (N, 3, size, size) normalised float32, the central 1 / ROTATE_MARGIN of each
    window turned by its angle (bilinear)."""
    outer = int(np.ceil(size * ROTATE_MARGIN))
    x = _resized(windows, outer)                                      # (N, 3, outer, outer)
    cos, sin = torch.as_tensor(np.cos(angles)).float(), torch.as_tensor(np.sin(angles)).float()
    k = size / outer                                                   # output covers the central part
    theta = torch.stack([torch.stack([cos * k, -sin * k, torch.zeros_like(cos)], -1),
                         torch.stack([sin * k, cos * k, torch.zeros_like(cos)], -1)], 1)  # (N, 2, 3)
    grid = F.affine_grid(theta, (len(windows), 3, size, size), align_corners=False)
    return _normalised(F.grid_sample(x, grid, mode="bilinear", align_corners=False), mean, std)


def sample_batch(pool: ContextPool, rng: np.random.Generator, batch_size: int, image_size: int, mean, std,
                 cfg: CropConfig = CropConfig(), batch: BatchConfig = BatchConfig()
                 ) -> tuple[torch.Tensor, list[str], torch.Tensor, torch.Tensor]:
    """One training batch: (B, 3, S, S) images, B x n captions, (B,) class ids, (B x n,) bool kind-only
    (n = ``batch.n_captions``; captions n * i .. n * i + n - 1 belong to image i).

    A kind is drawn by ``ObjectKind.weight`` (so the 18 shapes do not crowd out the blocks and
    bowls; ``batch.balance`` evens it out) or, with ``batch.p_lookalike``, among the lookalikes of
    the previous sample's kind; then a class of it present in the pool, then a random context of
    that class; the table class with probability ``cfg.p_empty``. kind-only[j]: caption j names its
    kind but no colour (a positive for every class of that kind, see ``train.clip_loss``). Crops get
    a random flip and a 90-degree turn (any angle with ``cfg.rotate``), and a lighting scale.
    """
    by_class = [np.flatnonzero(pool.classes == k) for k in range(N_CLASSES + 1)]
    kinds = sorted({int(CLASS_KIND[k]) for k in range(N_CLASSES) if by_class[k].size})
    weights = kind_weights(kinds, batch.kind_weights, batch.balance)
    in_kind = {k: [c for c in range(N_CLASSES) if CLASS_KIND[c] == k and by_class[c].size] for k in kinds}
    look = {k: [j for j in lookalike_kinds(k) if j in in_kind] for k in kinds}
    crops, angles, captions, ks, kind_only, previous = [], [], [], [], [], None
    for _ in range(batch_size):
        if rng.random() < cfg.p_empty and by_class[EMPTY_CLASS].size:
            k = EMPTY_CLASS
        else:
            # short-circuit: with p_lookalike = 0 the generator draws exactly as before it existed
            if batch.p_lookalike and previous is not None and look[previous] and rng.random() < batch.p_lookalike:
                kind = look[previous][rng.integers(len(look[previous]))]
            else:
                kind = kinds[rng.choice(len(kinds), p=weights / weights.sum())]
            options = in_kind[kind]
            k, previous = options[rng.integers(len(options))], kind
        i = by_class[k][rng.integers(by_class[k].size)]
        img = pool.images[i]
        top, left, side = crop_box(img.shape[0], float(pool.extent[i]), int(pool.source[i]), rng, cfg)
        if cfg.rotate:
            crop = _window(img, top + side / 2, left + side / 2, int(np.ceil(side * ROTATE_MARGIN)))
        else:
            crop = img[top:top + side, left:left + side]
        if rng.random() < 0.5:
            crop = crop[:, ::-1]
        if cfg.rotate:
            angles.append(rng.uniform(0, 2 * np.pi))
        else:
            crop = np.rot90(crop, int(rng.integers(4)))
        if cfg.brightness:
            crop = np.clip(crop * rng.uniform(1 - cfg.brightness, 1 + cfg.brightness), 0, 255).astype(np.uint8)
        crops.append(crop)
        for _ in range(batch.n_captions):
            text, only = caption(k, rng)
            captions.append(text)
            kind_only.append(only)
        ks.append(k)
    images = (rotate_crops(crops, np.asarray(angles), image_size, mean, std) if cfg.rotate
              else resize_crops(crops, image_size, mean, std))
    return images, captions, torch.as_tensor(ks), torch.as_tensor(kind_only)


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
