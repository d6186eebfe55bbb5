"""Rules that the oracle-succeeds tests cannot pin, pinned directly.

- Every task's success tolerance: one object moved (``resetBasePositionAndOrientation``, no physics)
  just inside and just outside its target gets full and no credit from the task's own
  ``goal_score`` (what ``reward`` pays). The tolerances are the README's table, written here.
- Max-over-views height fusion under occlusion, the 0.8 text/visual fusion ratio, and the centre
  of the place module's rotated crop.
"""
from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
import torch

from gem_lite.perception.fusion import fuse_heights_and_colours
from gem_lite.perception.geometry import yaw_to_quat
from gem_lite.relevancy.extractor import RelevancyConfig
from gem_lite.relevancy.visual import fuse_relevancy
from gem_lite.sim.env import Environment

STEP = 0.001  # m: how far inside / outside the boundary the object is put
TURN = np.deg2rad(1.0)


@pytest.fixture(scope="module")
def env():
    with Environment() as e:
        yield e


def put(env, body, xyz, yaw):
    p.resetBasePositionAndOrientation(body, [float(v) for v in xyz], yaw_to_quat(float(yaw)),
                                      physicsClientId=env.client)


def credit(env, goal, move) -> float:
    """The goal's score after ``move()`` (in units of the goal's max reward)."""
    move()
    return env.task.goal_score(env, goal) / goal.max_reward


POSE_TASKS = [  # task, position tolerance (m), rotation tolerance (deg) or None where rotation is ignored
    ("put-block-in-bowl-seen-colors", 0.05, None),
    ("stack-block-pyramid-seq-seen-colors", 0.01, 15),
    ("towers-of-hanoi-seq-seen-colors", 0.01, None),
    ("assembling-kits-seq-seen-colors", 0.01, 15),
    ("align-rope", 0.02, None),
]


@pytest.mark.parametrize("task, pos_eps, rot_eps_deg", POSE_TASKS)
def test_pose_tolerance_boundary(env, task, pos_eps, rot_eps_deg):
    env.reset(task, 0)
    goal = env.task.goals[0]
    body, target = goal.objects[0], goal.targets[int(np.flatnonzero(goal.matches[0])[0])]
    share = 1.0 / len(goal.objects)  # one object's part of the goal
    z = p.getBasePositionAndOrientation(body, physicsClientId=env.client)[0][2]
    tx, ty = target.position[:2]

    def at(dx, dyaw=0.0):
        return lambda: put(env, body, (tx + dx, ty, z), target.yaw + dyaw)

    inside, outside = credit(env, goal, at(pos_eps - STEP)), credit(env, goal, at(pos_eps + STEP))
    assert (inside - outside) / share == pytest.approx(1.0), (inside, outside)
    if rot_eps_deg is None:
        assert goal.symmetries[0] == 0  # rotation is ignored: any turn at the target keeps the credit
        assert credit(env, goal, at(0.0, np.deg2rad(40))) == pytest.approx(inside)
        return
    eps = np.deg2rad(rot_eps_deg)
    inside, outside = credit(env, goal, at(0.0, eps - TURN)), credit(env, goal, at(0.0, eps + TURN))
    assert (inside - outside) / share == pytest.approx(1.0), (inside, outside)
    sym = goal.symmetries[0]  # the tolerance is modulo the object's symmetry
    assert credit(env, goal, at(0.0, sym + eps - TURN)) == pytest.approx(inside)


ZONE_TASKS = [  # task, boundary tested, height cap (m) the README states, or None (footprint only)
    ("packing-shapes", "x", None),
    ("separating-piles-seen-colors", "x", None),
    ("packing-boxes-pairs-seen-colors", "z", 0.0525),
    ("pick-object-part-in-box-seen-colors", "x", None),
    ("pick-object-part-in-box-seen-colors", "z", 0.0525),
]


@pytest.mark.parametrize("task, axis, zmax", ZONE_TASKS)
def test_zone_boundary(env, task, axis, zmax):
    env.reset(task, 0)
    goal = env.task.goals[0]
    zone, body, pts = goal.zone, goal.objects[0], goal.points[0]  # pts (K, 3) in the object frame
    if hasattr(env.task, "grasp_on_part"):
        env.task.grasp_on_part = True  # the mug task pays only for a handle grasp (pinned below)
    if zmax is not None:
        assert zone.zmax == pytest.approx(zmax)
    total = sum(len(q) for q in goal.points)
    c, s = np.cos(zone.pose.yaw), np.sin(zone.pose.yaw)

    def at(offset):  # object turned like the zone, its sample points at zone-frame offset + pts
        d = np.asarray(offset)
        world = np.asarray(zone.pose.position) + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]])
        return lambda: put(env, body, world, zone.pose.yaw)

    centre = -(pts.max(0) + pts.min(0)) / 2
    safe_z = min(0.0, zone.zmax - pts[:, 2].max() - 0.01)
    if axis == "x":
        edge = zone.size[0] / 2 - pts[:, 0].max()
        offsets = [(edge - sign * STEP, centre[1], safe_z) for sign in (1, -1)]
        dropped = np.sum(np.isclose(pts[:, 0], pts[:, 0].max()))
    else:
        edge = zone.zmax - pts[:, 2].max()
        offsets = [(centre[0], centre[1], edge - sign * STEP) for sign in (1, -1)]
        dropped = np.sum(np.isclose(pts[:, 2], pts[:, 2].max()))
    inside, outside = (credit(env, goal, at(o)) for o in offsets)
    assert (inside - outside) * total == pytest.approx(dropped), (inside, outside)  # exactly those points
    if hasattr(env.task, "grasp_on_part"):
        env.task.grasp_on_part = False
        assert credit(env, goal, at(offsets[0])) == 0.0  # in the box, but held by the body: no credit


# ----- fusion, ratio and crop centre ---------------------------------------------------------------
def test_height_fusion_takes_the_maximum_over_the_views_that_see_a_cell():
    """Cell 0: view 0 sees only the table behind a block (occluded), view 1 the block's top. Cell 1:
    view 0 has no point (its value is garbage and must be ignored). Cell 2: nobody sees it."""
    heights = [np.array([[0.0, 9.0, 5.0]]), np.array([[0.04, 0.02, 5.0]]), np.array([[0.01, 0.03, 5.0]])]
    colours = [np.full((1, 3, 3), v, np.uint8) for v in (10, 20, 60)]
    seen = [np.array([[True, False, False]]), np.array([[True, True, False]]), np.array([[True, True, False]])]
    heightmap, colormap, best = fuse_heights_and_colours(heights, colours, seen)
    assert heightmap.tolist() == [[pytest.approx(0.04), pytest.approx(0.03), 0.0]]  # max, not the mean 0.0167
    assert best.tolist() == [[1, 2, -1]]
    assert colormap[0, :, 0].tolist() == [30, 40, 0]  # colour: mean over the views that see the cell


def test_text_visual_fusion_ratio_is_0_8():
    textual = np.array([[1.0, 0.0, 0.5]], np.float32)
    visual = np.array([[0.0, 1.0, 0.5]], np.float32)
    assert fuse_relevancy(textual, visual).tolist() == [[pytest.approx(0.8), pytest.approx(0.2), 0.5]]
    assert RelevancyConfig().text_visual_ratio == 0.8  # what the extractor passes (Sec. III-A)
    assert fuse_relevancy(textual, None).tolist() == textual.tolist()  # no crop retrieved: textual alone


@pytest.mark.parametrize("k", [5, 9])
def test_place_crop_is_centred_on_the_pick_cell_in_every_rotation(k):
    from gem_lite.models.place import crop_rotation_stack

    query = torch.zeros(1, 2, 20, 24)
    query[0, 0, 7, 11] = 1.0  # the pick cell
    query[0, 1, 7, 12] = 1.0  # its right-hand neighbour, to see the crop is not mirrored or shifted
    stack = crop_rotation_stack(query, torch.tensor([[7, 11]]), k, 4, mode="nearest")  # (1, 4, 2, k, k)
    c = k // 2
    for i in range(4):
        assert stack[0, i, 0].argmax().item() == c * k + c  # the pivot stays at the centre in every bin
    assert stack[0, 0, 1].argmax().item() == c * k + c + 1  # bin 0 is the unrotated neighbourhood
    assert stack[0, 0, 0, c, c] == pytest.approx(1.0)  # the soft disk mask leaves the centre whole
