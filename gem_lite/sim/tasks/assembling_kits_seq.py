"""assembling-kits-seq: "put the {color} {obj} in the {loc}{obj} hole" (CLIPort benchmark).

A fixed brown kit plate (0.28 x 0.20 x 0.005 m) at a random pose holds five hole silhouettes at the
benchmark's kit-frame positions, each with its own random yaw. Five shapes are drawn with
replacement (ids 0-13 on train seeds, 14-19 on val/test seeds; all 20 in '-full'), each gets a
distinct colour of the split and a hole of its own shape. Duplicated shapes are told apart by a
spatial word for their hole (``spatial_words``). Five sequential goals in random order, 1/5
each: the named object on its own hole, within 1 cm and 15 deg modulo the shape's symmetry.
max_steps = 5, so no mistake can be undone.

Differs from the benchmark in: holes are visual-only silhouettes (the benchmark's have a convex-
hull collision 0.9 mm above the plate, on which placed shapes rest); only xy and yaw are scored,
so this changes nothing measured.
"""
from __future__ import annotations

import numpy as np

import pybullet as p

from ...perception.instructions import template_of
from ...perception.geometry import yaw_to_quat
from ..colors import BROWNS, rgba, split_colors
from ..shapes import SHAPE_HEIGHT, SHAPE_NAMES, SYMMETRY, add_hole, add_shape, circumradius, split_shapes
from .task import Goal, Target, Task

KIT_SIZE = (0.28, 0.20, 0.005)  # m
KIT_FOOTING = 0.05  # m of collision below the plate (see ``add_kit``)
HOLE_XY = np.array([[-0.09, 0.045], [0.0, 0.045], [0.09, 0.045], [-0.045, -0.045], [0.045, -0.045]])
"""(5, 2) hole centres in the kit frame, metres (the benchmark's)."""
SHAPE_FOOTPRINT = 0.08  # m, the benchmark's spawn footprint of a shape
N_OBJECTS = 5


def spatial_words(holes_xy, shape_ids) -> list[str]:
    """The benchmark's word for each hole, from (n, 2) world xy of the holes and their shape ids.

    A shape that appears once gets "". A duplicate gets, by the first rule that holds against
    every other hole of its shape: "top " (its x is smaller and |dx| > |dy|), "bottom " (x larger,
    |dx| > |dy|), "left " (y smaller), "right " (y larger), else "middle ". The trailing space is
    part of the word, as the template is "{loc}{obj} hole".
    """
    xy = np.asarray(holes_xy, float)
    ids = list(shape_ids)
    if xy.shape != (len(ids), 2):
        raise ValueError(f"holes_xy must be (n, 2) for n = {len(ids)} shape ids, got {xy.shape}")
    words = []
    for i, sid in enumerate(ids):
        d = np.array([xy[j] - xy[i] for j, other in enumerate(ids) if j != i and other == sid]).reshape(-1, 2)
        farther = np.abs(d[:, 0]) > np.abs(d[:, 1])  # the others lie mostly along x
        if not len(d):
            words.append("")
        elif np.all((d[:, 0] > 0) & farther):
            words.append("top ")
        elif np.all((d[:, 0] < 0) & farther):
            words.append("bottom ")
        elif np.all(d[:, 1] > 0):
            words.append("left ")
        elif np.all(d[:, 1] < 0):
            words.append("right ")
        else:
            words.append("middle ")
    return words


def add_kit(client: int, xy, yaw: float) -> int:
    """The fixed brown kit plate, ``KIT_SIZE``, its centre at (x, y, 0.0025).

    Its collision box reaches ``KIT_FOOTING`` below the table (the visual is the 5 mm plate): the
    suction primitive lowers a held shape at up to 3.6 mm per physics step and the arm coasts on
    for a step after release, so a shape can end up 6 mm deep in a 5 mm plate, whose contact
    then ejects it downwards or sideways and flips it. A deep footing pushes it back up, as the
    ground does. The two fixed bodies never collide with each other.
    """
    half = [KIT_SIZE[0] / 2, KIT_SIZE[1] / 2, (KIT_SIZE[2] + KIT_FOOTING) / 2]
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, collisionFramePosition=[0, 0, -KIT_FOOTING / 2],
                                 physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[s / 2 for s in KIT_SIZE], rgbaColor=(*BROWNS["brown"], 1.0),
                              physicsClientId=client)
    return p.createMultiBody(0, col, vis, [float(xy[0]), float(xy[1]), KIT_SIZE[2] / 2], yaw_to_quat(yaw),
                             physicsClientId=client)


def kit_to_world(kit_xy, kit_yaw: float, local_xy) -> np.ndarray:
    """(n, 2) kit-frame points (m) -> world xy for a kit at ``kit_xy`` turned by ``kit_yaw``."""
    c, s = np.cos(kit_yaw), np.sin(kit_yaw)
    return np.asarray(local_xy, float) @ np.array([[c, s], [-s, c]]) + np.asarray(kit_xy, float)


class AssemblingKitsSeq(Task):
    """Put five coloured shapes, one instruction at a time, into their holes in a kit."""

    name = "assembling-kits-seq"
    variants = ("seen-colors", "unseen-colors", "full")
    completion = "done assembling kit."
    template = template_of(name).form  # the one table: perception.instructions

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        shape_ids = rng.choice(split_shapes(split, full=self.variant == "full"), size=N_OBJECTS, replace=True)
        colors = rng.permutation(split_colors(self.variant, split))[:N_OBJECTS]

        kit_radius = float(np.hypot(*KIT_SIZE[:2])) / 2
        kit_xy, kit_yaw = env.random_pose(kit_radius * np.sqrt(2), rng)
        kit = add_kit(env.client, kit_xy, kit_yaw)
        env.register(kit, kit_radius, movable=False)

        holes_xy = kit_to_world(kit_xy, kit_yaw, HOLE_XY)
        hole_yaws = rng.uniform(0, 2 * np.pi, N_OBJECTS)
        holes = []
        for sid, xy, yaw in zip(shape_ids, holes_xy, hole_yaws):
            holes.append(add_hole(env.client, int(sid), (*xy, KIT_SIZE[2]), float(yaw)))  # on the plate's top
            env.register(holes[-1], circumradius(int(sid)), movable=False)
        words = spatial_words(holes_xy, shape_ids)

        objects = []
        for sid, color in zip(shape_ids, colors):
            xy, yaw = env.random_pose(SHAPE_FOOTPRINT, rng)
            objects.append(add_shape(env.client, int(sid), rgba(color), (*xy, SHAPE_HEIGHT / 2), yaw))
            env.register(objects[-1], circumradius(int(sid)), movable=True)

        self.max_steps = N_OBJECTS
        self.goals = [Goal(
            objects=(objects[i],), symmetries=(SYMMETRY[shape_ids[i]],),
            targets=(Target((*holes_xy[i], KIT_SIZE[2]), float(hole_yaws[i])),), matches=np.ones((1, 1), bool),
            instruction=self.template.format(color=colors[i], obj=SHAPE_NAMES[shape_ids[i]], loc=words[i]),
            target_bodies=(holes[i],), max_reward=1 / N_OBJECTS, rotations=True)
            for i in rng.permutation(N_OBJECTS)]
        self.shape_ids = tuple(int(s) for s in shape_ids)
