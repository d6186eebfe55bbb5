"""separating-piles: "push the pile of {block_color} blocks into the {square_color} square" (CLIPort).

Two square zones of two colours (visual-only outlines, 0.12 m outer / 0.108 m inner; the reward
region is the larger 0.15 x 0.15 m square around them, as in the benchmark) and a pile of 50 small
1 cm blocks of a third colour, dropped without a free-space check over x in [0.40, 0.60],
y in [-0.10, 0.10] (so the pile may overlap a zone). One zone, chosen at random, is the target.
Reward = fraction of block centres inside the target zone (zone metric, one point per block);
max_steps = 20. The robot holds a spatula and every action is a push (``primitive = "push"``).

The benchmark's oracle for this task is its generic pick-place oracle turned into pushes; ours is
``oracle_action`` below: push the block farthest from the zone centre towards the centre.
"""
from __future__ import annotations

import numpy as np

from ...errors import StateError
from ...perception.instructions import template_of
from ..assets import SMALL_BLOCK_SIZE, add_small_block, add_visual_bars
from ...perception.geometry import TASK_BOUNDS
from ..colors import rgba, split_colors
from ..oracle import OracleFailure
from ...perception.action import Action, Pose
from .task import Goal, Target, Task, Zone

N_BLOCKS = 50
PILE_X, PILE_Y = (0.40, 0.60), (-0.10, 0.10)  # m, where the blocks are dropped
ZONE_SIZE = 0.15  # reward region (m); also the footprint used to place the zones
OUTLINE_OUTER, OUTLINE_INNER = 0.12, 0.108  # the drawn square (m): a 6 mm line
MIN_ZONE_DISTANCE = 0.20  # m between the two zone centres
BEHIND = 0.01  # m behind the chosen block where the oracle starts its push (the primitive adds 2 cm)


def outline_bars(outer: float = OUTLINE_OUTER, inner: float = OUTLINE_INNER) -> list:
    """The four bars of a square outline centred on the origin: [(centre xy, extents xy)]."""
    w, mid = (outer - inner) / 2, (outer + inner) / 4
    return [((0.0, mid), (outer, w)), ((0.0, -mid), (outer, w)),
            ((mid, 0.0), (w, inner)), ((-mid, 0.0), (w, inner))]


def in_zone(zone: Zone, xy: np.ndarray) -> np.ndarray:
    """(N,) bool: which of the (N, 2) world points lie inside the zone's footprint (zone frame)."""
    c, s = np.cos(zone.pose.yaw), np.sin(zone.pose.yaw)
    d = np.asarray(xy, float)[:, :2] - np.asarray(zone.pose.position[:2])
    local = d @ np.array([[c, -s], [s, c]])  # rows: world offsets rotated into the zone frame
    return (np.abs(local[:, 0]) < zone.size[0] / 2) & (np.abs(local[:, 1]) < zone.size[1] / 2)


class SeparatingPiles(Task):
    """Push a pile of 50 small blocks into the square of the named colour (two squares)."""

    name = "separating-piles"
    variants = ("seen-colors", "unseen-colors", "full")
    completion = "done separating pile."
    template = template_of(name).form  # the one table: perception.instructions
    primitive = "push"

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        # Three distinct colours, the benchmark's order: [zone 1, zone 2, blocks].
        *zone_colors, block_color = (str(c) for c in rng.choice(split_colors(self.variant, split), 3, replace=False))

        zones, zone_bodies = [], []
        for color in zone_colors:
            xy, yaw = self._zone_pose(env, rng, zones)
            zone_bodies.append(add_visual_bars(env.client, rgba(color), (*xy, 0.0), yaw, outline_bars()))
            env.register(zone_bodies[-1], ZONE_SIZE / np.sqrt(2), movable=False, label=f"{color} square")
            zones.append(Zone(Target((*xy, 0.0), yaw), (ZONE_SIZE, ZONE_SIZE)))
        target = int(rng.integers(2))
        zone, zone_body = zones[target], zone_bodies[target]

        blocks = []
        for _ in range(N_BLOCKS):  # as in the benchmark: no free-space check, overlaps pop apart
            xy = (rng.uniform(*PILE_X), rng.uniform(*PILE_Y))
            body = add_small_block(env.client, rgba(block_color), (*xy, SMALL_BLOCK_SIZE), rng.uniform(0, 2 * np.pi))
            env.register(body, SMALL_BLOCK_SIZE / np.sqrt(2), movable=True, label=f"{block_color} block")
            blocks.append(body)

        self.max_steps = 20
        self.goals = [Goal(
            objects=tuple(blocks), symmetries=(0.0,) * N_BLOCKS, targets=(zone.pose,),
            matches=np.ones((N_BLOCKS, 1), dtype=bool),
            instruction=self.template.format(block_color=block_color, square_color=zone_colors[target]),
            objects_outline=True, target_bodies=(zone_body,), target_outline=True, replace=True, rotations=False, metric="zone",
            zone=zone, points=(np.zeros((1, 3)),) * N_BLOCKS)]
        self.colors = {"pick": block_color, "place": zone_colors[target], "other": zone_colors[1 - target]}

    @staticmethod
    def _zone_pose(env, rng: np.random.Generator, others: list[Zone]) -> tuple[tuple[float, float], float]:
        """A free zone pose at least MIN_ZONE_DISTANCE from the other zones' centres (the
        benchmark redraws the second zone until it is). With our analytic free space the
        footprints' circles (radius 0.106 m each) already keep centres 0.21 m apart, so the
        redraw is a guard for other sizes rather than a loop that usually runs."""
        for _ in range(env.config.spawn_tries):
            xy, yaw = env.random_pose(ZONE_SIZE, rng)
            if all(np.hypot(xy[0] - z.pose.position[0], xy[1] - z.pose.position[1]) >= MIN_ZONE_DISTANCE
                   for z in others):
                return xy, yaw
        raise StateError(f"no zone pose {MIN_ZONE_DISTANCE} m from the others (seed {env.seed})")

    # ----- oracle ----------------------------------------------------------------------------
    def oracle_action(self, env, rng: np.random.Generator | None = None) -> Action:
        """The scripted push: start just behind the block farthest from the zone centre (on the
        line from the centre through it) and push to the centre. The primitive lands the blade
        2 cm further back and stops 5 cm short of the centre, which is still well inside the
        15 cm zone; blocks swept along the way end up in front of the blade. Blocks already in
        the zone are left alone, so pushes always come from outside and move blocks inwards.
        Deterministic: reads the block positions, draws nothing."""
        goal = self.goals[0]
        xy = np.array([self.object_pose(env, b)[0][:2] for b in goal.objects])
        outside = ~in_zone(goal.zone, xy)
        if not outside.any():
            raise OracleFailure("every block is already inside the target zone")
        centre = np.asarray(goal.zone.pose.position[:2])
        dist = np.where(outside, np.linalg.norm(xy - centre, axis=1), -1.0)
        block = xy[int(np.argmax(dist))]
        direction = (centre - block) / np.linalg.norm(centre - block)
        start = np.clip(block - BEHIND * direction, TASK_BOUNDS[:2, 0], TASK_BOUNDS[:2, 1])  # a valid action
        return Action(Pose((float(start[0]), float(start[1]), 0.0)), Pose((float(centre[0]), float(centre[1]), 0.0)))
