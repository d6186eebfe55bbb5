"""put-block-in-bowl: "put the {pick} blocks in a {place} bowl" (CLIPort benchmark).

1-3 fixed target bowls of the place colour, 1..n_bowls blocks of the pick colour, and exactly six
distractors (a block or a movable bowl with probability 0.5 each) whose colours cycle through the
whole 11-colour palette minus the two chosen ones, so training scenes can show unseen colours as
distractors (as in the benchmark). Each block scores 1/n_blocks when within 5 cm of any target
bowl; max_steps = n_blocks + 1.
"""
from __future__ import annotations

import numpy as np

from ...perception.instructions import template_of
from ..assets import BOWL_RADIUS, add_block, add_bowl
from ..colors import COLORS, rgba, split_colors
from .task import Goal, Target, Task

BOWL_FOOTPRINT = 2 * BOWL_RADIUS  # 0.12 m, the benchmark's bowl footprint
BLOCK_FOOTPRINT = 0.04
BLOCK_RADIUS = BLOCK_FOOTPRINT / np.sqrt(2)  # a circle around the block at any yaw


class PutBlockInBowl(Task):
    """Put the blocks of one colour into a bowl of another colour (1-3 bowls, 6 distractors)."""

    name = "put-block-in-bowl"
    variants = ("seen-colors", "unseen-colors", "full")
    pos_eps = 0.05
    completion = "done placing blocks in bowls."
    template = template_of(name).form  # the one table: perception.instructions

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        n_bowls = int(rng.integers(1, 4))
        n_blocks = int(rng.integers(1, n_bowls + 1))
        pick_color, place_color = rng.choice(split_colors(self.variant, split), size=2, replace=False)

        bowls = []
        for _ in range(n_bowls):
            xy, yaw = env.random_pose(BOWL_FOOTPRINT, rng)
            bowls.append((add_bowl(env.client, rgba(place_color), (*xy, 0.0), yaw, fixed=True), xy, yaw))
            env.register(bowls[-1][0], BOWL_RADIUS, movable=False)
        blocks = []
        for _ in range(n_blocks):
            xy, yaw = env.random_pose(BLOCK_FOOTPRINT, rng)
            blocks.append(add_block(env.client, rgba(pick_color), (*xy, 0.02), yaw))
            env.register(blocks[-1], BLOCK_RADIUS, movable=True)

        # Distractors: colours cycle through the palette minus the two goal colours, in dict order.
        others = [c for c in COLORS if c not in (pick_color, place_color)]
        for i in range(6):
            is_block = rng.random() < 0.5
            xy, yaw = env.random_pose(BLOCK_FOOTPRINT if is_block else BOWL_FOOTPRINT, rng)
            color = rgba(others[i % len(others)])
            body = add_block(env.client, color, (*xy, 0.02), yaw) if is_block else \
                add_bowl(env.client, color, (*xy, 0.0), yaw, fixed=False)
            env.register(body, BLOCK_RADIUS if is_block else BOWL_RADIUS, movable=True)

        self.max_steps = n_blocks + 1
        self.goals = [Goal(
            objects=tuple(blocks), symmetries=(0.0,) * n_blocks,
            targets=tuple(Target((*xy, 0.0), yaw) for _, xy, yaw in bowls),
            matches=np.ones((n_blocks, n_bowls), dtype=bool),
            instruction=self.template.format(pick=pick_color, place=place_color),
            target_bodies=tuple(b for b, _, _ in bowls), replace=False, rotations=True)]
        self.colors = {"pick": str(pick_color), "place": str(place_color)}
