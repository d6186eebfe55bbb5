"""packing-boxes-pairs: "pack all the {colors} blocks into the brown box" (CLIPort benchmark).

A fixed brown container of random size (x, y ~ U[0.05, 0.3] m, 0.05 m tall) whose interior is cut
by a random k-d tree into leaf boxes that exactly tile it (1 cm margins). Each leaf becomes a box
of one of min(2, n_leaves) relevant colours of the split, and is spawned at a random free place
on the table; four distractor boxes copy the sizes of random leaves and take other colours of the
split. One zone goal over all leaf boxes: the score is the fraction of their 2 cm grid points
inside the container's footprint and below 0.0525 m in its frame (the cap stops boxes being
stacked high). The oracle packs each box into its own slot (its "true pose"); max_steps = 20.

Deviations from the benchmark: free table space is computed from circumscribed circles (env's
analytic spawning), not from an eroded render, so very crowded scenes raise ``SceneError`` a
little more often than the benchmark's rejection; the container's colour is the benchmark's
brown, and so a brown box may be relevant, exactly as in the benchmark.
"""
from __future__ import annotations

import numpy as np

from ...perception.instructions import template_of
from ..assets import add_box, local_to_world
from ..colors import rgba, split_colors
from .task import Goal, Target, Task, Zone, box_points, spawn_container, spawn_footprint

MIN_DIM, MARGIN, HEIGHT = 0.05, 0.01, 0.05  # m: smallest leaf side, gap between leaves, box height
ZONE_ZMAX = 0.0525  # m above the container's centre: the benchmark's cap against stacking
N_DISTRACTORS = 4


def kd_split(lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Leaves (lo (3,), hi (3,)) of a random k-d tree over the box lo..hi (m).

    Only x or y sides longer than 2 MIN_DIM are split (one of them, equally likely); the cut is
    uniform, leaving at least MIN_DIM on each side, and the children are MARGIN apart. z never splits.
    """
    size = hi - lo
    axes = np.flatnonzero(size[:2] > 2 * MIN_DIM)
    if len(axes) == 0:
        return [(lo, hi)]
    axis = int(rng.choice(axes))
    cut = rng.uniform(lo[axis] + MIN_DIM, hi[axis] - MIN_DIM)
    hi_a, lo_b = hi.copy(), lo.copy()
    hi_a[axis], lo_b[axis] = cut - MARGIN / 2, cut + MARGIN / 2
    return kd_split(lo, hi_a, rng) + kd_split(lo_b, hi, rng)


class PackingBoxesPairs(Task):
    """Pack the boxes of two named colours into a brown container they exactly fill."""

    name = "packing-boxes-pairs"
    variants = ("seen-colors", "unseen-colors", "full")
    completion = "done packing blocks."
    template = template_of(name).form  # the one table: perception.instructions

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        zone_size = (*rng.uniform(0.05, 0.3, size=2), HEIGHT)
        container, zone_pose = spawn_container(env, rng, zone_size)
        zone_pos, zone_yaw = zone_pose.position, zone_pose.yaw

        leaves = kd_split(np.array([MARGIN, MARGIN, 0.0]), np.array([zone_size[0] - MARGIN, zone_size[1] - MARGIN,
                                                                      HEIGHT]), rng)
        palette = split_colors(self.variant, split)
        relevant = [str(c) for c in rng.choice(palette, size=min(2, len(leaves)), replace=False)]
        boxes, slots, points = [], [], []
        for lo, hi in leaves:
            size = hi - lo
            # Slot centre in the container frame, whose origin is the container's centre.
            centre = (lo + hi) / 2 - np.array([zone_size[0] / 2, zone_size[1] / 2, HEIGHT / 2])
            slots.append(Target(tuple(local_to_world(zone_pos, zone_yaw, centre)), zone_yaw))
            boxes.append(self._spawn_box(env, rng, size, rgba(relevant[int(rng.integers(len(relevant)))])))
            points.append(box_points(size))

        others = [c for c in palette if c not in relevant]
        for _ in range(N_DISTRACTORS):
            lo, hi = leaves[int(rng.integers(len(leaves)))]
            self._spawn_box(env, rng, hi - lo, rgba(others[int(rng.integers(len(others)))]))

        zone = Zone(zone_pose, tuple(zone_size[:2]), zmax=ZONE_ZMAX)
        n = len(boxes)
        self.goals = [Goal(
            objects=tuple(boxes), symmetries=(0.0,) * n, targets=tuple(slots), matches=np.eye(n, dtype=bool),
            instruction=self.template.format(colors=" and ".join(relevant)), target_bodies=(container,),
            metric="zone", zone=zone, points=tuple(points))]
        self.max_steps = 20
        self.colors = {"pick": relevant}

    @staticmethod
    def _spawn_box(env, rng: np.random.Generator, size: np.ndarray, color) -> int:
        """A 0.1 kg box of ``size`` (3,) m at a random free place on the table."""
        side, radius = spawn_footprint(size)
        xy, yaw = env.random_pose(side, rng)
        body = add_box(env.client, tuple(size), color, (*xy, size[2] / 2), yaw, mass=0.1)
        env.register(body, radius, movable=True)
        return body
