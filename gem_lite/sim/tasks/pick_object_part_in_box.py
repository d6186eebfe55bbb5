"""pick-object-part-in-box: "pick the {colour} mug by its handle and place it in the brown box".

After the GEM paper's real-world task (not part of the CLIPort benchmark): one mug of the target
colour, two distractor mugs and two distractor blocks of other colours of the split, and a fixed
brown box (container, 0.15-0.2 m square, 0.05 m tall). The mug counts as placed when its 2 cm grid
points lie inside the box (the packing tasks' zone metric, height cap 0.0525 m in the box frame)
**and** the suction held it by its handle: a mug carried by its body scores 0 wherever it lands.
max_steps = 2 (one try and one retry, the benchmark's n_objects + 1).

Which part was grasped: the suction attaches whatever body the tip touches (``robot.held``), so
this task watches the grasp through the simulator's per-frame callbacks: while the mug is held,
the tip's position in the mug frame (it is rigidly attached, so this is the suction point) is
tested against the handle box ``MUG_HANDLE``. The latest grasp decides. The goal's ``pick_part``
is the same box, so the oracle picks only on the handle.

Choices: mug colours exclude brown (the box's colour, named by the place phrase); distractor
colours come from the split, as packing-boxes-pairs' distractors.
"""
from __future__ import annotations

import numpy as np

from ...perception.instructions import template_of
from ..assets import MUG_HANDLE, MUG_HEIGHT, MUG_RADIUS, add_block, add_mug
from ..colors import rgba, split_colors
from .put_block_in_bowl import BLOCK_FOOTPRINT, BLOCK_RADIUS
from .task import Goal, Part, Target, Task, Zone, box_points, spawn_container, world_to_object

HANDLE = Part((*MUG_HANDLE[0][:2], 0.0), (*MUG_HANDLE[1][:2], MUG_HEIGHT + 0.01))
"""The handle's footprint at any height: x and y tell handle from body (the top-down surface points
lie at the rim's height, give or take rounding)."""
MUG_LO = np.array([-MUG_RADIUS, -MUG_RADIUS, 0.0])  # mug bounding box in its frame (m), handle included
MUG_HI = np.array([MUG_HANDLE[1][0], MUG_RADIUS, MUG_HEIGHT])
MUG_SPAWN_RADIUS = float(np.hypot(MUG_HI[0], MUG_HANDLE[1][1]))  # farthest point from the mug's axis
BOX_HEIGHT, ZONE_ZMAX = 0.05, 0.0525
N_DISTRACTOR_MUGS, N_DISTRACTOR_BLOCKS = 2, 2


class GraspMonitor:
    """Frame callback: while the suction holds ``body``, store on ``task`` whether the tip is on
    ``part`` (``task.grasp_on_part``: None = never grasped). Does nothing once ``env`` runs
    another task."""

    def __init__(self, env, task: Task, body: int, part: Part):
        self.env, self.task, self.body, self.part = env, task, body, part

    def __call__(self, *_) -> None:
        env = self.env
        if env.task is not self.task or env.robot.held != self.body:
            return
        tip = world_to_object(env.client, self.body, env.robot.tip_pose()[0][None])
        self.task.grasp_on_part = bool(self.part.contains(tip)[0])


class PickObjectPartInBox(Task):
    """Put the named mug into the brown box, carried by its handle."""

    name = "pick-object-part-in-box"
    variants = ("seen-colors", "unseen-colors", "full")
    completion = "done placing the mug in the box."
    template = template_of(name).form  # the one table: perception.instructions

    def build(self, env, rng: np.random.Generator, split: str) -> None:
        size = (*rng.uniform(0.15, 0.2, size=2), BOX_HEIGHT)
        box, target = spawn_container(env, rng, size)

        palette = [c for c in split_colors(self.variant, split) if c != "brown"]
        colors = [str(c) for c in rng.choice(palette, size=1 + N_DISTRACTOR_MUGS + N_DISTRACTOR_BLOCKS,
                                             replace=False)]
        mugs = [self._spawn_mug(env, rng, c) for c in colors[:1 + N_DISTRACTOR_MUGS]]
        for color in colors[1 + N_DISTRACTOR_MUGS:]:
            bxy, yaw = env.random_pose(BLOCK_FOOTPRINT, rng)
            env.register(add_block(env.client, rgba(color), (*bxy, 0.02), yaw), BLOCK_RADIUS, movable=True,
                         label=f"{color} block")

        self.set_mug_goal(env, mugs[0], colors[0], box, target, size)
        self.colors = {"pick": colors[0], "distractors": colors[1:]}

    def set_mug_goal(self, env, mug: int, color: str, box: int, target: Target, size) -> None:
        """The one goal (``mug`` into the box of footprint size[:2] at ``target``, by its handle),
        max_steps = 2, and the grasp monitor that the handle rule reads."""
        self.goals = [Goal(
            objects=(mug,), symmetries=(0.0,), targets=(target,), matches=np.ones((1, 1), dtype=bool),
            instruction=self.template.format(colour=color), target_bodies=(box,), metric="zone",
            zone=Zone(target, tuple(size[:2]), zmax=ZONE_ZMAX),
            points=(box_points(MUG_HI - MUG_LO) + (MUG_LO + MUG_HI) / 2,), pick_part=HANDLE,
            pick_symmetries=(2 * np.pi,))]  # a mug has none
        self.max_steps = 2
        self.grasp_on_part: bool | None = None
        # Replace the monitor of an earlier episode of this env (stale ones only ever return).
        env.frame_callbacks[:] = [c for c in env.frame_callbacks if not isinstance(c, GraspMonitor)]
        env.frame_callbacks.append(GraspMonitor(env, self, mug, HANDLE))

    def goal_score(self, env, goal: Goal) -> float:
        """The zone score, but 0 unless the latest grasp of the mug was on its handle."""
        return super().goal_score(env, goal) if self.grasp_on_part else 0.0

    @staticmethod
    def _spawn_mug(env, rng: np.random.Generator, color: str) -> int:
        mxy, yaw = env.random_pose(MUG_SPAWN_RADIUS * np.sqrt(2), rng)
        body = add_mug(env.client, rgba(color), (*mxy, 0.0), yaw)
        env.register(body, MUG_SPAWN_RADIUS, movable=True, label=f"{color} mug")
        return body
