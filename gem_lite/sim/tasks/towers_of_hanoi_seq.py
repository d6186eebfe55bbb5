"""towers-of-hanoi-seq: "move the {obj} ring to the {loc}", seven steps (CLIPort benchmark).

A fixed stand with three rods (on the lighter brown side, the middle and the darker brown side)
and three rings of outer radii 3, 3.5 and 4 cm, all starting on the lighter side's rod, smallest
on top. The goals are the standard seven-move solution that carries the tower to the darker side:
ring 0 -> darker, 1 -> middle, 0 -> middle, 2 -> darker, 0 -> lighter, 1 -> darker, 0 -> darker.
Each move is worth 1/7 and needs the ring's centre within 1 cm of its rod (rotation ignored);
max_steps = 14. The three ring colours are distinct colours of the split.

Deviations from the benchmark: the stand is three fixed tile-and-rod bodies (each rod has its own
segmentation id, the ground truth of its place phrase) and the rings are 8 radial boxes instead
of an 8-piece convex decomposition of a mesh; both keep the benchmark's dimensions.
"""
from __future__ import annotations

import numpy as np

from ...perception.instructions import template_of
from ..assets import (HANOI_ROD, HANOI_ROD_Y, HANOI_TILE, HANOI_TILE_HEIGHT, RING_OUTER, add_hanoi_stand, add_ring,
                      local_to_world)
from ..colors import BROWNS, rgba, split_colors
from .task import Goal, Target, Task, spawn_footprint

ROD_NAMES = ("lighter brown side", "middle of the stand", "darker brown side")
RING_START_Z = (0.015, 0.0, -0.015)
"""Ring centres above the rod's centre point at reset (m); they drop onto each other and settle."""


def hanoi_moves(n: int, source: int = 0, target: int = 2, spare: int = 1) -> list[tuple[int, int]]:
    """The optimal (2^n - 1)-move solution as (ring, rod) pairs, ring 0 the smallest."""
    if n == 0:
        return []
    return (hanoi_moves(n - 1, source, spare, target) + [(n - 1, target)]
            + hanoi_moves(n - 1, spare, target, source))


SOLUTION = tuple(hanoi_moves(3))
"""(ring, rod) per move: ((0, 2), (1, 1), (0, 1), (2, 2), (0, 0), (1, 2), (0, 2))."""


class TowersOfHanoiSeq(Task):
    """Move a three-ring tower from one rod to another, one named ring per step."""

    name = "towers-of-hanoi-seq"
    variants = ("seen-colors", "unseen-colors", "full")
    completion = "solved towers of hanoi."
    template = template_of(name).form  # the one table: perception.instructions

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        side, radius = spawn_footprint((HANOI_TILE, 3 * HANOI_TILE))
        xy, yaw = env.random_pose(side, rng)
        stand_pos = (*xy, HANOI_TILE_HEIGHT / 2)  # the tiles rest on the table
        browns = [BROWNS[b] + (1.0,) for b in ("lightbrown", "brown", "darkbrown")]
        stands = add_hanoi_stand(env.client, stand_pos, yaw, browns)
        for body, y, name in zip(stands, HANOI_ROD_Y, ROD_NAMES):  # the middle one's circle covers the stand
            env.register(body, radius if y == 0 else 0.0, movable=False, label=name)
        rods = [local_to_world(stand_pos, yaw, (0, y, HANOI_ROD[2])) for y in HANOI_ROD_Y]

        colors = [str(c) for c in rng.choice(split_colors(self.variant, split), size=3, replace=False)]
        rings = []
        for outer, color, dz in zip(RING_OUTER, colors, RING_START_Z):
            rings.append(add_ring(env.client, outer, rgba(color), (rods[0][0], rods[0][1], rods[0][2] + dz), yaw))
            env.register(rings[-1], outer, movable=True, label=f"{color} ring")

        self.goals = [Goal(
            objects=(rings[ring],), symmetries=(0.0,), targets=(Target(tuple(rods[rod]), 0.0),),
            matches=np.ones((1, 1), dtype=bool),
            instruction=self.template.format(obj=colors[ring], loc=ROD_NAMES[rod]),
            target_bodies=(stands[rod],), objects_outline=True,  # "the blue ring" names its hole too
            max_reward=1 / 7) for ring, rod in SOLUTION]
        self.max_steps = 14
        self.colors = {"rings": colors}
