"""The scripted expert, generic over tasks: it reads only the current goal record.

Benchmark rules: take the first goal; unless ``replace``, objects already at a target (and those
targets) are set aside; visit the remaining objects farthest-from-target first and pick the first
one visible in the oracle's top-down segmentation. Pick at a pixel drawn uniformly from the
object's visible mask, at the height of the oracle heightmap there. Place so that the object lands
exactly on its nearest allowed target with the grasp offset preserved:
place = target * (object^-1 * pick), with the object's orientation reduced to yaw.

Pick yaw (not the benchmark's, whose oracle always uses tool yaw 0): the object's yaw reduced
modulo its shape symmetry (``Goal.pick_symmetries``, ``grasp_yaw``), so that the pick angle label
says how the object lies (Eq. 4) instead of nothing. The object still turns by target yaw - object
yaw, so it lands exactly where the yaw-0 oracle put it.

Place yaw (not the benchmark's either): a round object (pick symmetry 0) whose goal ignores yaw
(symmetry 0), such as a Hanoi ring, is carried unturned. The benchmark turns it onto the target's
world yaw, an angle that neither the reward nor the ring's look can reveal; as a label it scatters
the place pixel around a circle about the rod (the grasp offset turned by an arbitrary angle).

A task whose actions these rules do not fit defines its own ``oracle_action(env, rng)``, which is
used instead (separating-piles: pushes, not picks).

Beyond the benchmark: a goal with a ``pick_part`` (e.g. a mug's handle) restricts the pick pixels
to those whose surface point lies on that part, at least the suction tip's radius inside it.
"""
from __future__ import annotations

import numpy as np

from ..errors import StateError
from ..perception.geometry import wrap_angle
from ..perception.action import Action, Pose
from .tasks.task import world_to_object

TIP_RADIUS = 0.004
"""m, the suction tip's radius: a pick on a part keeps the whole tip on it, not half over its edge."""


class OracleFailure(StateError):
    """The oracle cannot act (no goal left, or no goal object is visible)."""


def _rot(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def oracle_action(env, rng: np.random.Generator | None = None) -> Action:
    """The expert's next pick-and-place for ``env``'s current goal; raises OracleFailure."""
    task = env.task
    rng = env.rng if rng is None else rng
    if not task.goals:
        raise OracleFailure("no goal left: the episode is complete")
    if hasattr(task, "oracle_action"):
        return task.oracle_action(env, rng)
    goal = task.goals[0]
    matches = goal.matches.copy()
    n_obj, n_targ = matches.shape
    if not goal.replace:  # an object already on a target keeps it; nobody else may use it
        for i in range(n_obj):
            for j in range(n_targ):
                if matches[i, j] and task.is_match(env, goal, i, goal.targets[j]):
                    matches[i, :] = False
                    matches[:, j] = False
                    break

    poses = [task.object_pose(env, body) for body in goal.objects]
    nearest, dist = [], []
    for i, (pos, _) in enumerate(poses):
        allowed = np.flatnonzero(matches[i])
        d = [np.linalg.norm(pos[:2] - np.asarray(goal.targets[j].position[:2])) for j in allowed]
        nearest.append(allowed[int(np.argmin(d))] if len(d) else -1)
        dist.append(min(d) if len(d) else 0.0)

    top = env.oracle_top_down()
    for i in np.argsort(dist)[::-1]:  # farthest first
        if dist[i] == 0.0:
            continue
        rows, cols = _pick_pixels(env, top, goal.objects[i], goal.pick_part)
        if len(rows) == 0:
            continue
        k = int(rng.integers(len(rows)))
        pick_xyz = top.grid.pix_to_xyz(rows[k], cols[k], top.heightmap)
        pick_yaw = grasp_yaw(poses[i][1], goal.pick_symmetry(i))
        # A round object whose goal ignores yaw is carried unturned: any turn would be a label
        # that neither the reward nor the object's look can tell.
        turn = goal.rotations and not (goal.symmetries[i] == 0 and goal.pick_symmetry(i) == 0)
        return Action(Pose(tuple(pick_xyz), pick_yaw),
                      _place_pose(pick_xyz, pick_yaw, poses[i], goal.targets[nearest[i]], turn))
    raise OracleFailure(f"no object of the goal is visible or unplaced (task {task.full_name}, seed {env.seed})")


def _pick_pixels(env, top, body: int, part=None) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of ``body``'s visible pixels, only those on ``part`` (object frame) if given."""
    rows, cols = np.nonzero(top.segmentation == body)
    if part is None:
        return rows, cols
    x, y = top.grid.pix_to_xy(rows, cols)
    z = np.asarray(top.grid.bounds)[2, 0] + top.heightmap[rows, cols]
    keep = part.contains(world_to_object(env.client, body, np.stack([x, y, z], -1)), margin=TIP_RADIUS)
    return rows[keep], cols[keep]


def grasp_yaw(object_yaw: float, symmetry: float) -> float:
    """The tool yaw aligned with an object: its yaw reduced modulo ``symmetry`` into [-s/2, s/2)
    (the short way for the wrist); 0 for a round object (symmetry 0)."""
    if symmetry <= 0:
        return 0.0
    return float(object_yaw - symmetry * np.floor(object_yaw / symmetry + 0.5))


def _place_pose(pick_xyz: np.ndarray, pick_yaw: float, obj_pose, target, turn: bool) -> Pose:
    """Tool pose that carries the object from ``obj_pose`` (pos, yaw), held at tool yaw ``pick_yaw``,
    onto ``target``. With ``turn`` the object turns by target yaw - object yaw (place yaw - pick
    yaw); without, it keeps its yaw and the grasp offset keeps its world direction."""
    obj_pos, obj_yaw = obj_pose
    delta = float(wrap_angle(target.yaw - obj_yaw)) if turn else 0.0
    place_xy = np.asarray(target.position[:2]) + _rot(delta) @ (pick_xyz[:2] - obj_pos[:2])
    place_z = target.position[2] + (pick_xyz[2] - obj_pos[2])
    return Pose((float(place_xy[0]), float(place_xy[1]), float(place_z)), float(wrap_angle(pick_yaw + delta)))
