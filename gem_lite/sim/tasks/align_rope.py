"""align-rope: "align the rope from {direction}" (CLIPort benchmark).

A green three-sided square (visual only, side = the rope length L = 0.283 m, open towards its +y
"front") and a rope of 20 beads (``gem_lite.sim.rope``) dropped as a column at a free spot. The
rope must lie along one of four sides between two corners; bead i's target is
a + (i + 0.5)(b - a)/20. Either end may go to either corner (match matrix identity + anti-identity).
Reward = fraction of beads within 2 cm of an allowed target (pose metric, rotation ignored);
max_steps = 20.

Pick-and-place as the benchmark's for this task: lift only 2 cm and carry slowly (0.001 rad per
physics step), so a carried bead drags the rope along the table instead of swinging it. Two more
settings keep a pulled 0.1 kg bead from twisting the arm (``PickPlaceConfig``): the wrist turns
the short way, and the suction holds the bead on a pivot (position only, no tip contact). The
descents keep the benchmark's coarse joint tolerance (0.01 rad): with the fine one of the rigid
tasks, test seed 10001 scored 0.6 instead of 1.0.
"""
from __future__ import annotations

import numpy as np

from ...perception.instructions import template_of
from ..assets import add_visual_bars
from ..colors import rgba
from ..rope import N_BEADS, ROPE_LENGTH, add_rope
from .task import Goal, Target, Task

SQUARE_RGBA = (0.0, 1.0, 0.0, 1.0)  # the benchmark's pure green, not the palette's
BAR_WIDTH = 0.01  # m
ROPE_FOOTPRINT = 0.1  # m, free square needed where the rope column is dropped

L = ROPE_LENGTH
CORNERS = ((L / 2, L / 2), (-L / 2, L / 2), (L / 2, -L / 2), (-L / 2, -L / 2))
"""Corners c0..c3 in the square frame (m): c0, c1 the open front's tips, c2, c3 the back corners."""
SIDES = (((0, 1), "front left tip to front right tip"),
         ((0, 2), "front right tip to back right corner"),
         ((1, 3), "front left tip to back left corner"),
         ((3, 2), "back right corner to back left corner"))
"""(corner a, corner b) and the benchmark's words for each of the four alignments."""


def square_bars(length: float = L, width: float = BAR_WIDTH) -> list:
    """The three bars of the square (back side along x at -y, two sides along y), centred frame."""
    h = length / 2 - width / 2
    return [((0.0, -h), (length, width)), ((h, 0.0), (width, length)), ((-h, 0.0), (width, length))]


def bead_targets(a, b, n: int = N_BEADS) -> np.ndarray:
    """(n, 2) evenly spaced targets from corner a to corner b (world xy, m): bead i at
    a + (i + 0.5)(b - a)/n, so the chain's ends sit half a spacing inside the corners."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a + (np.arange(n)[:, None] + 0.5) * (b - a) / n


class AlignRope(Task):
    """Lay the rope along the named side of the three-sided square, end to end."""

    name = "align-rope"
    variants = ()
    pos_eps = 0.02
    completion = "done aligning the rope."
    template = template_of(name).form  # the one table: perception.instructions
    primitive_options = {"lift": 0.02, "carry_speed": 0.001, "short_turn": True, "grip": "pivot",
                         "descend_tolerance": 0.01}

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        xy, yaw = env.random_pose(L, rng)
        square = add_visual_bars(env.client, SQUARE_RGBA, (*xy, 0.0), yaw, square_bars())
        env.register(square, L / np.sqrt(2), movable=False)
        c, s = np.cos(yaw), np.sin(yaw)
        corners = np.asarray(CORNERS) @ np.array([[c, s], [-s, c]]) + np.asarray(xy)  # square -> world

        (ia, ib), direction = SIDES[int(rng.integers(len(SIDES)))]
        targets = bead_targets(corners[ia], corners[ib])

        rope_xy, _ = env.random_pose(ROPE_FOOTPRINT, rng)
        beads = add_rope(env.client, rope_xy, rgba("red"), rng)
        for bead in beads:  # one entry per bead, all at the column's xy (free space for later spawns)
            env.register(bead, ROPE_FOOTPRINT / 2, movable=True)

        self.max_steps = 20
        self.goals = [Goal(
            objects=tuple(beads), symmetries=(0.0,) * N_BEADS,
            targets=tuple(Target((float(x), float(y), 0.001)) for x, y in targets),
            matches=np.eye(N_BEADS, dtype=bool) | np.eye(N_BEADS, dtype=bool)[::-1],
            instruction=self.template.format(direction=direction), target_bodies=(square,),
            target_outline=True, replace=False, rotations=False)]
        self.direction = direction
