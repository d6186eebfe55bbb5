"""spatial-mug-in-box: the paper's spatial generalisation testbed (Sec. IV-C).

"pick the red mug by its handle and place it in the brown box": one red mug and a fixed brown box
(0.18 m square, 5 cm tall, at (0.5, 0.35) m, yaw 0), nothing else, so that the mug's pose is the
only thing that changes. The mug stands at one of 12 poses of an axis:

| axis | the 12 poses (world frame) |
|---|---|
| translations | a 3 x 4 grid, x in (0.35, 0.5, 0.65) m, y in (-0.38, -0.22, -0.06, 0.10) m, yaw 0 |
| rotations | (0.5, -0.14) m, yaw 2 pi k / 12, k = 0 .. 11 |

Pose k is ``study_poses(axis)[k]``; poses are numbered x-major (translations) or by k
(rotations). Variant '{axis}-n{n}-s{s}': training and validation seeds show the n poses of
``study.training_subset(n, s)`` in turn, test seeds show all 12 in turn (``study.episode_item``),
so a test episode's pose says whether training saw it (``seen_poses``). Scoring, the handle rule
and max_steps = 2 are pick-object-part-in-box's.
"""
from __future__ import annotations

import numpy as np

from ...errors import InputError
from ...perception.instructions import template_of
from ..assets import add_container, add_mug
from ..colors import BROWNS, rgba
from .pick_object_part_in_box import MUG_SPAWN_RADIUS, PickObjectPartInBox
from .study import N_ITEMS, episode_item, parse_subset, training_subset
from .task import Target, spawn_footprint

AXES = ("translations", "rotations")
TRANSLATION_X = (0.35, 0.5, 0.65)  # m
TRANSLATION_Y = (-0.38, -0.22, -0.06, 0.10)  # m: the nearest pose is 0.25 m from the box centre
ROTATION_XY = (0.5, -0.14)  # m
BOX_XY, BOX_SIZE = (0.5, 0.35), (0.18, 0.18, 0.05)  # m
SUBSET_SALT = 1204  # this study's subsets are its own (``study.training_subset``)
MUG_COLOR = "red"
POSE_POINTS = (12, 6, 3, 1)
"""The study's numbers of training poses (paper Sec. IV-C)."""


def study_poses(axis: str) -> np.ndarray:
    """(12, 3) mug poses of ``axis``: x, y in metres (world frame) and yaw in rad."""
    if axis == "translations":
        return np.array([(x, y, 0.0) for x in TRANSLATION_X for y in TRANSLATION_Y])
    if axis == "rotations":
        return np.array([(*ROTATION_XY, 2 * np.pi * k / N_ITEMS) for k in range(N_ITEMS)])
    raise InputError(f"unknown axis {axis!r}; valid: {', '.join(AXES)}")


def parse_variant(variant: str) -> tuple[str, int, int]:
    """'translations-n6-s0' -> ('translations', 6, 0): axis, training poses, subset seed."""
    axis, _, subset = (variant or "").partition("-")
    if axis not in AXES:
        raise InputError(f"spatial-mug-in-box variant {variant!r} must start with an axis: {', '.join(AXES)}")
    return (axis, *parse_subset(subset, "spatial-mug-in-box"))


def seen_poses(variant: str) -> tuple[int, ...]:
    """The pose indices the variant's training and validation seeds show."""
    _, n, s = parse_variant(variant)
    return training_subset(n, s, SUBSET_SALT)


def pose_index(variant: str, seed: int, split: str) -> int:
    """The pose (0 .. 11) an episode of ``seed`` shows: one of the seen poses when training or
    validating, any of the 12 on test seeds."""
    poses = seen_poses(variant) if split in ("train", "val") else tuple(range(N_ITEMS))
    return episode_item(seed, split, poses)


class SpatialMugInBox(PickObjectPartInBox):
    """The red mug at one of 12 poses into a fixed brown box, carried by its handle."""

    name = "spatial-mug-in-box"
    variants = tuple(f"{axis}-n12-s0" for axis in AXES)  # listed examples; has_variant reads any N, S
    variant_rule = " (or '{axis}-n<N>-s<S>': N training poses of 12, subset seed S)"
    template = template_of(name).form
    parse_variant = staticmethod(parse_variant)  # any N, S (``Task.has_variant``)

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        axis, _, _ = parse_variant(self.variant)
        self.pose = pose_index(self.variant, env.seed, split)
        x, y, yaw = study_poses(axis)[self.pose]
        target = Target((*BOX_XY, BOX_SIZE[2] / 2), 0.0)
        box = add_container(env.client, BOX_SIZE, BROWNS["brown"] + (1.0,), target.position, target.yaw)
        env.register(box, spawn_footprint(BOX_SIZE)[1], movable=False, label="brown box")
        mug = add_mug(env.client, rgba(MUG_COLOR), (x, y, 0.0), yaw)
        env.register(mug, MUG_SPAWN_RADIUS, movable=True, label=f"{MUG_COLOR} mug")
        self.set_mug_goal(env, mug, MUG_COLOR, box, target, BOX_SIZE)
        self.colors = {"pick": MUG_COLOR, "distractors": []}
