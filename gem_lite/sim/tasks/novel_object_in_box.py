"""novel-object-in-box: the paper's novel-object testbed (Sec. IV-C).

"pick the {object} and place it into the brown box": the named object and three distractors,
all four distinct objects of the 12-object set (``object_set.OBJECT_SET``), each in its own
colour (never brown, the box's), at random free poses (so the objects' order on the table is
shuffled in every episode), and a brown box (container, 0.15-0.2 m square, 5 cm tall) at a random
free pose. The object counts as placed when its origin lies inside the box footprint (packing-
shapes' rule); max_steps = 2 (one try, one retry).

Variant 'n{n}-s{s}': the training objects are ``study.training_subset(n, s)``; training and
validation seeds name them in turn, test seeds name the other 12 - n in turn (all 12 when n = 12,
where nothing is left unseen), so the test score is the score on objects and words no
demonstration showed (``held_out_objects``). Distractors come from all 12 in every split.
"""
from __future__ import annotations

import numpy as np

from ...perception.instructions import template_of
from ..colors import COLORS, rgba
from .object_set import OBJECT_SET
from .study import N_ITEMS, episode_item, parse_subset, training_subset
from .task import Goal, Task, Zone, spawn_container

BOX_HEIGHT = 0.05  # m
N_DISTRACTORS = 3
SUBSET_SALT = 1205  # this study's subsets are its own (``study.training_subset``)
ZONE_POINTS = np.zeros((1, 3))  # the object's origin only (packing-shapes' rule)
N_TRAIN_POINTS = (12, 9, 6, 3)
"""The study's numbers of training objects (paper Sec. IV-C)."""


def training_objects(variant: str) -> tuple[int, ...]:
    """Indices into ``OBJECT_SET`` of the objects the variant's demonstrations name."""
    return training_subset(*parse_subset(variant, "novel-object-in-box"), SUBSET_SALT)


def held_out_objects(variant: str) -> tuple[int, ...]:
    """The objects its test seeds name: those training never named (all 12 when it named all)."""
    seen = training_objects(variant)
    return tuple(i for i in range(N_ITEMS) if i not in seen) or seen


def target_object(variant: str, seed: int, split: str) -> int:
    """The object (index into ``OBJECT_SET``) an episode of ``seed`` names."""
    objects = held_out_objects(variant) if split == "test" else training_objects(variant)
    return episode_item(seed, split, objects)


class NovelObjectInBox(Task):
    """Put the named object of the 12-object set, among three others, into a brown box."""

    name = "novel-object-in-box"
    variants = ("n12-s0", "n3-s0")  # listed examples (all seen, 9 unseen); has_variant reads any N, S
    variant_rule = " (or 'n<N>-s<S>': N training objects of 12, subset seed S)"
    completion = "done placing the object in the box."
    template = template_of(name).form
    parse_variant = staticmethod(training_objects)  # any N, S (``Task.has_variant``)

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        size = (*rng.uniform(0.15, 0.2, size=2), BOX_HEIGHT)
        box, target = spawn_container(env, rng, size)
        first = target_object(self.variant, env.seed, split)
        others = rng.choice([i for i in range(N_ITEMS) if i != first], size=N_DISTRACTORS, replace=False)
        self.objects = (first, *(int(i) for i in others))
        colors = rng.choice([c for c in COLORS if c != "brown"], size=len(self.objects), replace=False)
        bodies = []
        for i, color in zip(self.objects, colors):
            kind = OBJECT_SET[i]
            xy, yaw = env.random_pose(kind.radius * np.sqrt(2), rng)
            bodies.append(kind.build(env.client, rgba(str(color)), xy, yaw))
            env.register(bodies[-1], kind.radius, movable=True, label=f"{color} {kind.name}")
        kind = OBJECT_SET[first]
        self.goals = [Goal(
            objects=(bodies[0],), symmetries=(0.0,), targets=(target,), matches=np.ones((1, 1), bool),
            instruction=self.template.format(obj=kind.name), target_bodies=(box,), metric="zone",
            zone=Zone(target, tuple(size[:2])), points=(ZONE_POINTS,), pick_part=kind.part,
            pick_symmetries=(kind.symmetry,))]
        self.max_steps = 2
