"""The paper's numbers for the tables the benchmark reproduces (``gem_paper.tex``, Tables I, III, V).

Scores are 100 x mean reward over 50 test episodes (the paper's protocol). Kit task names are
used; the paper's "packing-box-pairs" is ``packing-boxes-pairs`` and its "packing-unseen-shapes"
is ``packing-shapes`` (the kit's packing-shapes tests on unseen shapes only). The paper has no
pick-object-part-in-box (the kit's version of its real-world mug task) and the kit has no Google
objects tasks, so neither appears here.
"""
from __future__ import annotations

TABLE_I_DEMOS = (10, 20, 100)

TABLE_I: dict[tuple[str, str], tuple[float, float, float]] = {
    # (kit task variant, row) -> scores at 10, 20, 100 demos; rows: kit model names, "gem-multi"
    ("packing-boxes-pairs-seen-colors", "transporter-lan"): (50.4, 72.4, 86.8),
    ("packing-boxes-pairs-seen-colors", "cliport"): (63.2, 78.3, 88.2),
    ("packing-boxes-pairs-seen-colors", "gem"): (79.6, 86.7, 91.8),
    ("packing-boxes-pairs-seen-colors", "gem-multi"): (90.6, 90.7, 93.8),
    ("packing-boxes-pairs-unseen-colors", "transporter-lan"): (41.2, 40.4, 60.7),
    ("packing-boxes-pairs-unseen-colors", "cliport"): (28.8, 64.2, 71.4),
    ("packing-boxes-pairs-unseen-colors", "gem"): (67.3, 71.4, 78.2),
    ("packing-boxes-pairs-unseen-colors", "gem-multi"): (73.8, 78.2, 78.2),
    ("stack-block-pyramid-seq-seen-colors", "transporter-lan"): (52.0, 72.7, 94.3),
    ("stack-block-pyramid-seq-seen-colors", "cliport"): (22.8, 39.5, 50.5),
    ("stack-block-pyramid-seq-seen-colors", "gem"): (70.7, 82.7, 96.3),
    ("stack-block-pyramid-seq-seen-colors", "gem-multi"): (94.3, 95.3, 95.0),
    ("stack-block-pyramid-seq-unseen-colors", "transporter-lan"): (18.0, 26.0, 17.0),
    ("stack-block-pyramid-seq-unseen-colors", "cliport"): (21.8, 19.2, 27.7),
    ("stack-block-pyramid-seq-unseen-colors", "gem"): (59.3, 73.7, 84.3),
    ("stack-block-pyramid-seq-unseen-colors", "gem-multi"): (76.0, 89.3, 78.7),
    ("separating-piles-seen-colors", "transporter-lan"): (40.0, 60.0, 92.0),
    ("separating-piles-seen-colors", "cliport"): (53.1, 56.0, 74.8),
    ("separating-piles-seen-colors", "gem"): (82.3, 75.4, 78.8),
    ("separating-piles-seen-colors", "gem-multi"): (94.2, 96.2, 92.0),
    ("separating-piles-unseen-colors", "transporter-lan"): (56.0, 73.8, 52.3),
    ("separating-piles-unseen-colors", "cliport"): (56.4, 66.0, 72.5),
    ("separating-piles-unseen-colors", "gem"): (60.0, 91.8, 96.6),
    ("separating-piles-unseen-colors", "gem-multi"): (89.0, 97.6, 96.6),
    ("towers-of-hanoi-seq-seen-colors", "transporter-lan"): (81.1, 88.6, 95.7),
    ("towers-of-hanoi-seq-seen-colors", "cliport"): (75.1, 75.0, 91.1),
    ("towers-of-hanoi-seq-seen-colors", "gem"): (88.3, 93.4, 100.0),
    ("towers-of-hanoi-seq-seen-colors", "gem-multi"): (96.3, 99.4, 98.9),
    ("towers-of-hanoi-seq-unseen-colors", "transporter-lan"): (43.4, 48.3, 60.0),
    ("towers-of-hanoi-seq-unseen-colors", "cliport"): (57.6, 47.3, 99.4),
    ("towers-of-hanoi-seq-unseen-colors", "gem"): (83.1, 87.7, 98.0),
    ("towers-of-hanoi-seq-unseen-colors", "gem-multi"): (93.4, 98.0, 97.1),
    ("align-rope", "transporter-lan"): (11.5, 33.7, 72.4),
    ("align-rope", "cliport"): (30.0, 16.9, 51.5),
    ("align-rope", "gem"): (31.6, 38.6, 69.0),
    ("align-rope", "gem-multi"): (62.6, 59.6, 58.6),
    ("packing-shapes", "transporter-lan"): (24.0, 26.0, 30.0),
    ("packing-shapes", "cliport"): (29.0, 24.0, 34.0),
    ("packing-shapes", "gem"): (54.0, 44.0, 52.0),
    ("packing-shapes", "gem-multi"): (60.0, 50.0, 52.0),
    ("assembling-kits-seq-seen-colors", "transporter-lan"): (26.4, 39.2, 58.4),
    ("assembling-kits-seq-seen-colors", "cliport"): (17.8, 24.8, 39.4),
    ("assembling-kits-seq-seen-colors", "gem"): (42.8, 47.2, 62.4),
    ("assembling-kits-seq-seen-colors", "gem-multi"): (55.6, 62.0, 56.8),
    ("assembling-kits-seq-unseen-colors", "transporter-lan"): (20.0, 24.8, 23.6),
    ("assembling-kits-seq-unseen-colors", "cliport"): (16.6, 20.6, 36.6),
    ("assembling-kits-seq-unseen-colors", "gem"): (34.4, 40.0, 62.8),
    ("assembling-kits-seq-unseen-colors", "gem-multi"): (53.2, 58.0, 46.4),
    ("put-block-in-bowl-seen-colors", "transporter-lan"): (42.7, 68.7, 86.3),
    ("put-block-in-bowl-seen-colors", "cliport"): (37.2, 55.6, 92.7),
    ("put-block-in-bowl-seen-colors", "gem"): (94.0, 98.3, 100.0),
    ("put-block-in-bowl-seen-colors", "gem-multi"): (100.0, 100.0, 100.0),
    ("put-block-in-bowl-unseen-colors", "transporter-lan"): (12.0, 17.0, 36.0),
    ("put-block-in-bowl-unseen-colors", "cliport"): (50.8, 41.7, 51.8),
    ("put-block-in-bowl-unseen-colors", "gem"): (87.7, 92.0, 94.3),
    ("put-block-in-bowl-unseen-colors", "gem-multi"): (95.3, 97.0, 97.0),
}
"""Table I (CLIPort benchmark tasks, 50 test episodes)."""

TABLE_III_DEMOS = 100
TABLE_III: dict[str, tuple[float, float]] = {
    # ablation name (``models.ablation_names()``) -> (pyramid seen, pyramid unseen) at 100 demos
    "none": (94.0, 84.3),
    "no-relevancy": (91.7, 21.0),
    "no-multiview-relevancy": (63.0, 34.3),
    "no-visual-relevancy": (91.3, 82.7),
    "no-steerable-kernel": (7.7, 1.7),
    "no-language-kernel": (90.7, 61.3),
}
"""Table III (ablations on stack-block-pyramid-seq). Its "CLIP -> Ground DINO" row (83.7 / 21.7)
swaps the relevancy backend for a detector the kit does not have and is left out."""

TABLE_V_DEMOS = 100
TABLE_V: dict[tuple[str, int], tuple[float, float]] = {
    # (model, camera views) -> (put-block-in-bowl seen, unseen) at 100 demos
    ("gem", 1): (98.0, 79.0), ("gem", 2): (100.0, 88.3), ("gem", 3): (100.0, 96.0),
    ("cliport", 1): (98.0, 36.0), ("cliport", 2): (92.7, 45.3), ("cliport", 3): (95.3, 38.7),
}
"""Table V (number of camera views, 100 demos, put-block-in-bowl)."""
