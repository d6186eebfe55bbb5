"""packing-shapes: "pack the {obj} in the brown box" (CLIPort benchmark).

Five distinct shapes (ids 0-13 on train seeds, 14-19 on val/test seeds), coloured with the first
five of the split's shuffled colours (the training palette when training, the evaluation palette
otherwise), and a fixed brown open box whose footprint is U[0.1, 0.15] m per side. Only object 0
is the goal; one step (max_steps = 1).

Zone metric, and the benchmark's quirk: its zone points come from a 2 cm grid over the *visual
dims*, which for a mesh are the mesh scale (0.003, 0.003, 0.001), so each shape has a single point
1.5 mm off its origin, and success means "the shape's centre is inside the box footprint". We
keep that rule, on purpose and everywhere: one point at the object origin (``ZONE_POINTS``), so
that scores compare with the published numbers. A shape half over a wall still scores 1.
"""
from __future__ import annotations

import numpy as np

from ...perception.instructions import template_of
from ..colors import split_colors
from ..colors import rgba as color_rgba
from ..shapes import SHAPE_HEIGHT, SHAPE_NAMES, add_shape, circumradius, split_shapes
from .task import Goal, Task, Zone, spawn_container

ZONE_POINTS = np.zeros((1, 3))
"""Each shape's zone sample points in its own frame: its origin only (the benchmark's effective rule)."""
BOX_HEIGHT = 0.05  # m, container wall height
SHAPE_FOOTPRINT = 0.08  # m, the benchmark's spawn footprint of a shape
N_OBJECTS = 5


class PackingShapes(Task):
    """Put the named shape, one of five, into a brown box."""

    name = "packing-shapes"
    completion = "done packing shapes."
    template = template_of(name).form  # the one table: perception.instructions

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        shape_ids = rng.choice(split_shapes(split), size=N_OBJECTS, replace=False)
        colors = rng.permutation(split_colors("unseen-colors", split))[:N_OBJECTS]

        size = tuple(float(s) for s in rng.uniform(0.1, 0.15, 2))
        box, box_pose = spawn_container(env, rng, (*size, BOX_HEIGHT))

        objects = []
        for sid, color in zip(shape_ids, colors):
            obj_xy, obj_yaw = env.random_pose(SHAPE_FOOTPRINT, rng)
            objects.append(add_shape(env.client, int(sid), color_rgba(color), (*obj_xy, SHAPE_HEIGHT / 2), obj_yaw))
            env.register(objects[-1], circumradius(int(sid)), movable=True)

        zone = Zone(box_pose, size)
        self.max_steps = 1
        self.goals = [Goal(
            objects=(objects[0],), symmetries=(0.0,), targets=(zone.pose,), matches=np.ones((1, 1), bool),
            instruction=self.template.format(obj=SHAPE_NAMES[shape_ids[0]]), target_bodies=(box,),
            rotations=True, metric="zone", zone=zone, points=(ZONE_POINTS,))]
        self.shape_ids = tuple(int(s) for s in shape_ids)
