"""stack-block-pyramid-seq: "put the {pick} block on {place}", six steps (CLIPort benchmark).

A fixed stand of three brown tiles (lightest, middle, darkest along its y) and six 4 cm blocks of
six different colours of the split. The blocks must build a 3-2-1 pyramid on the stand in a fixed
order, one instruction per block: c0 on the lightest tile, c1 on the middle one, c2 on the darkest,
c3 on c0 and c1, c4 on c1 and c2, c5 on c3 and c4. Each sub-goal is worth 1/6 and needs the block
within 1 cm and 15 degrees (modulo its pi/2 symmetry) of its pyramid slot; max_steps = 12.

Deviations from the benchmark: the stand is three separate fixed tile bodies (not one URDF), so
each tile has its own segmentation id and "the lightest brown block" names exactly one body; the
colours come from a permutation of the split drawn from the episode's generator (the benchmark
shuffles its module-level colour list in place, so later episodes depended on history).
"""
from __future__ import annotations

import numpy as np

from ...perception.instructions import template_of
from ..assets import STAND_TILE_Y, local_to_world, add_block, add_stacking_stand
from ..colors import BROWNS, rgba, split_colors
from .put_block_in_bowl import BLOCK_FOOTPRINT, BLOCK_RADIUS
from .task import Goal, Target, Task, spawn_footprint

SLOTS = ((0, -0.05, 0.03), (0, 0.0, 0.03), (0, 0.05, 0.03),  # bottom row, on the tiles
         (0, -0.025, 0.08), (0, 0.025, 0.08),  # middle row
         (0, 0.0, 0.13))  # top
"""Block centres in the stand frame (m), in instruction order."""
PLACES = ("the lightest brown block", "the middle brown block", "the darkest brown block",
          "the {c0} and {c1} blocks", "the {c1} and {c2} blocks", "the {c3} and {c4} blocks")
SUPPORTS = ((), (), (), (0, 1), (1, 2), (3, 4))
"""Which blocks each slot rests on (the bodies its place phrase names; the bottom row names tiles)."""
STAND_SIZE = (0.05, 0.15)  # m, the benchmark's stand footprint


class StackBlockPyramidSeq(Task):
    """Stack six blocks into a pyramid on a three-tile stand, one named block per step."""

    name = "stack-block-pyramid-seq"
    variants = ("seen-colors", "unseen-colors", "full")
    completion = "done stacking block pyramid."
    template = template_of(name).form  # the one table: perception.instructions

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        side, radius = spawn_footprint(STAND_SIZE)
        xy, stand_yaw = env.random_pose(side, rng)
        stand_pos = (*xy, 0.0025)
        browns = [BROWNS[b] + (1.0,) for b in ("lightbrown", "brown", "darkbrown")]
        tiles = add_stacking_stand(env.client, stand_pos, stand_yaw, browns)
        for tile, y in zip(tiles, STAND_TILE_Y):  # the middle tile's circle covers the whole stand
            env.register(tile, radius if y == 0 else 0.0, movable=False)

        colors = [str(c) for c in rng.permutation(split_colors(self.variant, split))[:6]]
        blocks = []
        for color in colors:
            bxy, yaw = env.random_pose(BLOCK_FOOTPRINT, rng)
            blocks.append(add_block(env.client, rgba(color), (*bxy, 0.02), yaw))
            env.register(blocks[-1], BLOCK_RADIUS, movable=True)

        names = {f"c{i}": c for i, c in enumerate(colors)}
        self.goals = [Goal(
            objects=(blocks[i],), symmetries=(np.pi / 2,),
            targets=(Target(tuple(local_to_world(stand_pos, stand_yaw, slot)), stand_yaw),),
            matches=np.ones((1, 1), dtype=bool),
            instruction=self.template.format(pick=colors[i], place=PLACES[i].format(**names)),
            target_bodies=tuple(blocks[j] for j in SUPPORTS[i]) or (tiles[i],),
            max_reward=1 / 6) for i, slot in enumerate(SLOTS)]
        self.max_steps = 12
        self.colors = {"blocks": colors}
