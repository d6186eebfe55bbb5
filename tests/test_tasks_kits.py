"""Kitting shapes, assembling-kits-seq and packing-shapes: splits, symmetry, the spatial words,
language, the meshes, and a placed shape keeping its commanded yaw (oracle success, determinism and
replays: ``test_tasks.py``)."""
import collections
import re

import numpy as np
import pybullet as p
import pytest
from helpers import color_name

from gem_lite.perception.geometry import quat_to_yaw, yaw_to_quat
from gem_lite.relevancy.language import parse_instruction
from gem_lite.sim import shapes
from gem_lite.sim.colors import EVAL_COLORS, TRAIN_COLORS
from gem_lite.sim.oracle import oracle_action
from gem_lite.sim.robot import _R_DOWN, tool_quat
from gem_lite.sim.tasks import Goal, Target
from gem_lite.sim.tasks.assembling_kits_seq import HOLE_XY, kit_to_world, spatial_words

KITS = ["assembling-kits-seq-seen-colors", "assembling-kits-seq-unseen-colors", "assembling-kits-seq-full"]
TASKS = KITS + ["packing-shapes"]


def teleport(env, body, x, y, yaw, z=0.015):
    p.resetBasePositionAndOrientation(body, (x, y, z), yaw_to_quat(yaw), physicsClientId=env.client)


# ----------------------------------------------------------------------------- oracle
# ----------------------------------------------------------------------------- splits
@pytest.mark.parametrize("task,split,ids,palette", [
    (KITS[1], "train", shapes.TRAIN_SHAPES, TRAIN_COLORS), (KITS[1], "test", shapes.TEST_SHAPES, EVAL_COLORS),
    (KITS[0], "test", shapes.TEST_SHAPES, TRAIN_COLORS), ("packing-shapes", "train", shapes.TRAIN_SHAPES, TRAIN_COLORS),
    ("packing-shapes", "val", shapes.TEST_SHAPES, EVAL_COLORS)])
def test_shape_and_colour_splits(env, task, split, ids, palette):
    first = {"train": 0, "val": 1, "test": 10001}[split]
    used_ids, used_colors = set(), set()
    for seed in range(first, first + 12, 2):
        env.reset(task, seed, split)
        used_ids |= set(env.task.shape_ids)
        colors = {color_name(env, b) for b in env.movable}  # the five shapes are the only movable bodies
        used_colors |= colors
        assert len(colors) == 5  # one distinct colour per shape
        if task.startswith("packing"):
            assert len(set(env.task.shape_ids)) == 5  # distinct shapes, drawn without replacement
    assert used_ids <= set(ids) and len(used_ids) >= 4, used_ids
    assert used_colors <= set(palette), used_colors


def test_full_variant_draws_train_and_test_shapes(env):
    used = set()
    for seed in range(10001, 10025, 2):
        env.reset(KITS[2], seed, "test")
        used |= set(env.task.shape_ids)
    assert used & set(shapes.TRAIN_SHAPES) and used & set(shapes.TEST_SHAPES)


def test_split_shapes_rejects_a_bad_split():
    with pytest.raises(ValueError, match="valid splits"):
        shapes.split_shapes("testing")


# ----------------------------------------------------------------------------- symmetry
def _iou(sid: int, angle: float) -> float:
    g = np.linspace(-0.035, 0.035, 141)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    c, s = np.cos(angle), np.sin(angle)
    a, b = shapes.contains(sid, xy), shapes.contains(sid, xy @ np.array([[c, -s], [s, c]]))  # b: rotated by angle
    return (a & b).sum() / (a | b).sum()


@pytest.mark.parametrize("sid", range(20))
def test_outlines_have_the_symmetry_of_the_table(sid):
    sym = shapes.SYMMETRY[sid]
    if sym == 0:  # circle, ring: any rotation
        assert min(_iou(sid, a) for a in (0.3, 1.0, 2.0)) > 0.97
    elif sym < 2 * np.pi:
        assert _iou(sid, sym) > 0.97 and _iou(sid, sym / 2) < 0.92
    else:  # asymmetric: no half or quarter turn maps it onto itself
        assert max(_iou(sid, a) for a in (np.pi / 2, np.pi, 3 * np.pi / 2)) < 0.9


@pytest.mark.parametrize("sid", [2, 3, 6, 7, 10, 17, 5, 12, 18, 11])
def test_shape_rotated_by_its_symmetry_still_matches_its_hole(env, sid):
    env.reset(KITS[0], 10001, "test")
    body = shapes.add_shape(env.client, sid, (1, 0, 0, 1), (0.5, 0.3, 0.01))
    target = Target((0.5, 0.3, 0.005), 0.4)
    goal = Goal((body,), (shapes.SYMMETRY[sid],), (target,), np.ones((1, 1), bool), "x")
    sym = shapes.SYMMETRY[sid]
    for extra, expected in [(0.0, True), (sym, True), (-sym, True), (np.deg2rad(10), True),
                            (np.deg2rad(30), sym == 0)]:
        teleport(env, body, 0.5, 0.3, 0.4 + extra)
        assert env.task.is_match(env, goal, 0, target) == expected, (sid, extra)
    for dx, expected in [(0.008, True), (0.012, False)]:  # pos_eps 1 cm
        teleport(env, body, 0.5 + dx, 0.3, 0.4)
        assert env.task.is_match(env, goal, 0, target) == expected


# ----------------------------------------------------------------------------- spatial words
def test_spatial_words_follow_the_benchmark_rule():
    holes = kit_to_world((0.5, 0.0), 0.0, HOLE_XY)  # kit not turned: its first row (holes 0-2) along x
    np.testing.assert_allclose(holes[0], [0.41, 0.045])
    assert spatial_words(holes, [3, 3, 5, 6, 7]) == ["top ", "bottom ", "", "", ""]  # same row: along x
    assert spatial_words(holes, [3, 3, 3, 6, 7]) == ["top ", "middle ", "bottom ", "", ""]
    assert spatial_words(holes, [3, 5, 6, 3, 7]) == ["right ", "", "", "left ", ""]  # |dy| > |dx|
    assert spatial_words(holes, [3, 5, 3, 3, 7]) == ["middle ", "", "bottom ", "left ", ""]
    turned = kit_to_world((0.5, 0.0), np.pi / 2, HOLE_XY)  # the top row now runs along y
    assert spatial_words(turned, [3, 3, 5, 6, 7]) == ["left ", "right ", "", "", ""]
    with pytest.raises(ValueError, match="holes_xy"):
        spatial_words(holes[:3], [3, 3, 5, 6, 7])


def test_duplicates_get_words_in_the_instructions(env):
    seen = collections.Counter()
    for seed in range(10001, 10013, 2):
        env.reset(KITS[1], seed, "test")
        for sid, goal in zip(env.task.shape_ids, env.task.goals):
            m = re.fullmatch(r"put the (\w+) (.+) in the (top |bottom |left |right |middle )?(.+) hole",
                             goal.instruction)
            assert m and m.group(2) == m.group(4), goal.instruction
            seen[m.group(3) or ""] += 1
    assert seen[""] and sum(v for k, v in seen.items() if k) > 0  # 5 draws from 6 test shapes repeat often


# ----------------------------------------------------------------------------- language
@pytest.mark.parametrize("task", [KITS[0], "packing-shapes"])
def test_instructions_parse_into_pick_and_place_phrases(env, task):
    for seed in range(10001, 10009, 2):
        env.reset(task, seed, "test")
        for goal in env.task.goals:
            parsed = parse_instruction(goal.instruction, task)
            body = goal.objects[0]
            if task == "packing-shapes":
                assert parsed.pick in [n.lower() for n in shapes.SHAPE_NAMES] and parsed.place == "brown box"
            else:
                color = color_name(env, body)
                assert parsed.pick.startswith(color + " ") and parsed.place.endswith(" hole")
                shape = parsed.pick[len(color) + 1:]
                assert shape in [n.lower() for n in shapes.SHAPE_NAMES]
                assert re.fullmatch(rf"((top|bottom|left|right|middle) )?{shape} hole", parsed.place)


# ----------------------------------------------------------------------------- shapes and bodies
def test_visual_keeps_the_hole_collision_is_the_convex_hull(env):
    env.reset(KITS[0], 10001, "test")
    x, y = 0.68, 0.42  # free table in this scene
    ring = shapes.add_shape(env.client, 16, (1, 0, 0, 1), (x, y, 0.01))
    env.register(ring, shapes.circumradius(16), movable=True)
    top = env.oracle_top_down()
    u, v = top.grid.xy_to_pix(x, y)
    assert top.segmentation[u, v] == env.workspace  # the ring's hole shows the table
    u, v = top.grid.xy_to_pix(x + 0.8 * shapes.SHAPE_HALF, y)
    assert top.segmentation[u, v] == ring and abs(top.heightmap[u, v] - 0.02) < 0.002  # flat top at 2 cm
    hit = p.rayTest((x, y, 0.2), (x, y, -0.01), physicsClientId=env.client)[0]
    assert hit[0] == ring  # ... but the collision hull covers it
    lo, hi = map(np.array, p.getAABB(ring, physicsClientId=env.client))
    np.testing.assert_allclose(hi - lo - 0.004, [0.06, 0.06, 0.02], atol=0.001)  # getAABB pads 2 mm a side


def test_mesh_faces_point_outwards_and_cover_the_outline():
    for sid in range(20):
        mesh = shapes.shape_mesh(sid)
        v, n, tri = np.array(mesh.vertices), np.array(mesh.normals), np.array(mesh.indices).reshape(-1, 3)
        face_n = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
        assert np.all(np.einsum("ij,ij->i", face_n, n[tri[:, 0]]) > 0), sid  # winding agrees with normals
        assert np.allclose(np.linalg.norm(n, axis=1), 1)
        top = tri[np.all(n[tri][:, :, 2] > 0.5, axis=1)]
        area = 0.5 * np.linalg.norm(np.cross(v[top[:, 1]] - v[top[:, 0]], v[top[:, 2]] - v[top[:, 0]]), axis=1).sum()
        g = np.linspace(-0.035, 0.035, 281)
        raster = shapes.contains(sid, np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)).mean() * 0.07 ** 2
        assert area >= raster * 0.97, sid  # pieces may overlap, never leave a gap
        assert mesh.obj.count("\nv ") + mesh.obj.startswith("v ") == len(v)
        assert np.abs(np.array(mesh.hull)[:, :2]).max() <= shapes.SHAPE_HALF + 1e-9


def test_bad_shape_ids_raise(env):
    env.reset(KITS[0], 10001, "test")
    for bad in (20, -1, 2.0, "star"):
        with pytest.raises(ValueError, match="shape id"):
            shapes.add_shape(env.client, bad, (1, 0, 0, 1), (0.5, 0.3, 0.01))


def test_zone_rule_is_the_shape_origin_inside_the_box(env):
    env.reset("packing-shapes", 10001, "test")
    goal = env.task.goals[0]
    zone, body = goal.zone, goal.objects[0]
    c, s = np.cos(zone.pose.yaw), np.sin(zone.pose.yaw)
    inside = np.array(zone.pose.position[:2]) + np.array([c, s]) * (zone.size[0] / 2 - 0.004)
    outside = np.array(zone.pose.position[:2]) + np.array([c, s]) * (zone.size[0] / 2 + 0.004)
    teleport(env, body, *inside, 0.0, z=0.06)  # 4 mm inside the wall line: most of the shape hangs out
    assert env.task.zone_fraction(env, goal) == 1.0
    teleport(env, body, *outside, 0.0, z=0.06)
    assert env.task.zone_fraction(env, goal) == 0.0


def test_tool_yaw_is_the_commanded_yaw():
    """robot.tool_quat used to turn yaw t into pi - t whenever cos(t) > 0 (a half-turn quaternion
    with its signs read off a zero antisymmetric part): every kitting placement came out rotated."""
    for yaw in np.linspace(-np.pi, np.pi, 37):
        R = np.array(p.getMatrixFromQuaternion(tool_quat(yaw))).reshape(3, 3) @ _R_DOWN.T
        assert abs(np.angle(np.exp(1j * (np.arctan2(R[1, 0], R[0, 0]) - yaw)))) < 1e-9, yaw
        assert np.allclose(np.array(p.getMatrixFromQuaternion(tool_quat(yaw))).reshape(3, 3)[:, 2], (0, 0, -1))


def test_placed_shape_lands_with_the_commanded_yaw(env):
    env.reset(KITS[0], 10005, "test")
    goal = env.task.goals[0]
    env.step(oracle_action(env))
    pos, quat = p.getBasePositionAndOrientation(goal.objects[0], physicsClientId=env.client)
    target = goal.targets[0]
    assert np.linalg.norm(np.array(pos[:2]) - target.position[:2]) < 0.005
    err = np.mod(quat_to_yaw(quat) - target.yaw, 2 * np.pi)
    assert min(err, 2 * np.pi - err) < env.task.rot_eps  # was off by pi - 2 yaw before the fix


# ----------------------------------------------------------------------------- replay HTML
