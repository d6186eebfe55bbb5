"""The benchmark's Tableau palette and its colour splits.

Returned as tuples (immutable): the benchmark hands out its module-level lists and some tasks then
shuffle them in place, so the colours of later episodes depend on history. Ours cannot.
"""
from __future__ import annotations
from ..errors import InputError

COLORS: dict[str, tuple[int, int, int]] = {  # RGB 0-255, in the benchmark's dict order
    "blue": (78, 121, 167),
    "red": (255, 87, 89),
    "green": (89, 169, 79),
    "orange": (242, 142, 43),
    "yellow": (237, 201, 72),
    "purple": (176, 122, 161),
    "pink": (255, 157, 167),
    "cyan": (118, 183, 178),
    "brown": (156, 117, 95),
    "white": (255, 255, 255),
    "gray": (186, 176, 172),
}
TRAIN_COLORS = ("blue", "red", "green", "yellow", "brown", "gray", "cyan")
EVAL_COLORS = ("blue", "red", "green", "orange", "purple", "pink", "white")
"""blue, red and green are in both; orange, purple, pink and white are never seen in training."""

UNSEEN_MEANING = ("Unseen colours are unseen in the demonstrations only, as in the paper (whose CLIP saw every "
                  "colour on the internet): the bundled tiny-sim CLIPs were pretrained on the kit's own renders "
                  "with all 11 colours.")
"""The sentence every results table prints beside its seen / unseen scores."""

BROWNS = {  # fixed shades of stands, kits and containers (RGB 0-1)
    "lightbrown": (0.91764706, 0.68823529, 0.55882353),
    "brown": (0.61176471, 0.45882353, 0.37254902),
    "darkbrown": (0.30588235, 0.22941176, 0.18627451),
}

SPLITS = ("train", "val", "test")


def rgba(name: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """Palette colour name -> RGBA in [0, 1] for pybullet."""
    r, g, b = COLORS[name]
    return (r / 255, g / 255, b / 255, alpha)


def split_colors(variant: str, split: str) -> tuple[str, ...]:
    """Colour names a goal object may take.

    variant: 'seen-colors' (always TRAIN_COLORS), 'unseen-colors' (TRAIN_COLORS when training,
    EVAL_COLORS for val and test) or 'full' (the union, in palette order).
    """
    if split not in SPLITS:
        raise InputError(f"unknown split {split!r}; valid splits: {', '.join(SPLITS)}")
    if variant == "seen-colors":
        return TRAIN_COLORS
    if variant == "unseen-colors":
        return TRAIN_COLORS if split == "train" else EVAL_COLORS
    if variant == "full":
        return tuple(c for c in COLORS if c in TRAIN_COLORS or c in EVAL_COLORS)
    raise InputError(f"unknown colour variant {variant!r}; valid: seen-colors, unseen-colors, full")
