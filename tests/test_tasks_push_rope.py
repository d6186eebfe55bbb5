"""separating-piles (push primitive, spatula, pile oracle) and align-rope (bead chain, 2 cm lift).

Their oracle scores, determinism and replays are checked with every task's in ``test_tasks.py``;
everything here uses one reset or one action.
"""
import numpy as np
import pybullet as p
import pytest
from helpers import color_name

from gem_lite.perception.action import Action, Pose
from gem_lite.relevancy.language import parse_instruction
from gem_lite.sim.colors import EVAL_COLORS, TRAIN_COLORS
from gem_lite.sim.oracle import oracle_action
from gem_lite.sim.primitives import PushConfig, push_path
from gem_lite.sim.rope import N_BEADS, SPACING, bead_gaps
from gem_lite.sim.tasks.align_rope import CORNERS, L, bead_targets
from gem_lite.sim.tasks.separating_piles import MIN_ZONE_DISTANCE, N_BLOCKS, in_zone, outline_bars

PILES = ["separating-piles-seen-colors", "separating-piles-unseen-colors"]
ROPE = "align-rope"


def positions(env, bodies) -> np.ndarray:
    return np.array([p.getBasePositionAndOrientation(b, physicsClientId=env.client)[0] for b in bodies])


def teleport(env, body, xy, z):
    p.resetBasePositionAndOrientation(body, (*xy, z), (0, 0, 0, 1), physicsClientId=env.client)


# ----------------------------------------------------------------------------- oracle
# ----------------------------------------------------------------------------- scenes
def test_pile_scene_follows_the_benchmark(env):
    for seed in range(10001, 10011, 2):
        _, info = env.reset(PILES[0], seed, "test")
        goal = env.task.goals[0]
        zones = [b for b in env.objects if b not in goal.objects]
        assert len(goal.objects) == N_BLOCKS and len(zones) == 2 and info["max_steps"] == 20
        centres = positions(env, zones)
        assert np.linalg.norm(centres[0, :2] - centres[1, :2]) >= MIN_ZONE_DISTANCE
        assert goal.zone.size == (0.15, 0.15) and goal.replace and goal.metric == "zone"
        assert all(pts.shape == (1, 3) for pts in goal.points)
        blocks = positions(env, goal.objects)  # dropped over the pile region, then popped apart
        assert np.all(np.abs(blocks[:, 0] - 0.5) < 0.12) and np.all(np.abs(blocks[:, 1]) < 0.12)
        assert np.all(blocks[:, 2] < 0.03)
        assert all(p.getCollisionShapeData(z, -1, physicsClientId=env.client) == () for z in zones)  # visual only
    for (x, y), (dx, dy) in outline_bars():  # a 6 mm line: outer edges at 6 cm, inner at 5.4 cm
        across, width = (abs(y), dy) if x == 0 else (abs(x), dx)
        assert across + width / 2 == pytest.approx(0.06) and across - width / 2 == pytest.approx(0.054)


def test_zone_reward_counts_block_centres(env):
    env.reset(PILES[0], 10001, "test")
    goal = env.task.goals[0]
    centre = np.asarray(goal.zone.pose.position[:2])
    for i, block in enumerate(goal.objects):  # all in, then 10 of them just outside the 15 cm square
        teleport(env, block, centre + [0.01 * (i % 7) - 0.03, 0.01 * (i // 7) - 0.035], 0.005)
    assert env.task.zone_fraction(env, goal) == 1.0
    yaw = goal.zone.pose.yaw
    out = centre + 0.08 * np.array([np.cos(yaw), np.sin(yaw)])  # 8 cm along the zone's own x axis
    for block in goal.objects[:10]:
        teleport(env, block, out, 0.005)
    assert env.task.zone_fraction(env, goal) == pytest.approx(0.8)
    assert in_zone(goal.zone, positions(env, goal.objects)).sum() == 40


@pytest.mark.parametrize("task,palette", [(PILES[1], EVAL_COLORS), (PILES[0], TRAIN_COLORS)])
def test_pile_colour_split_on_test_seeds(env, task, palette):
    used = set()
    for seed in range(10001, 10041, 2):
        _, info = env.reset(task, seed, "test")
        goal = env.task.goals[0]
        zones = [b for b in env.objects if b not in goal.objects]
        names = {color_name(env, b) for b in goal.objects}
        assert len(names) == 1
        block = names.pop()
        target = color_name(env, goal.target_bodies[0])
        other = ({color_name(env, z) for z in zones} - {target}).pop()
        assert {block, target, other} <= set(palette) and len({block, target, other}) == 3, seed
        assert info["instruction"] == f"push the pile of {block} blocks into the {target} square"
        used |= {block, target, other}
    if palette is EVAL_COLORS:
        assert used & {"orange", "purple", "pink", "white"}


def test_instructions_parse(env):
    for seed in range(10001, 10007, 2):
        _, info = env.reset(PILES[1], seed, "test")
        goals = parse_instruction(info["instruction"], task=PILES[1])
        assert goals.pick == f"{env.task.colors['pick']} block" and goals.place == f"{env.task.colors['place']} square"
    directions = set()
    for seed in range(10001, 10025, 2):
        _, info = env.reset(ROPE, seed, "test")
        goals = parse_instruction(info["instruction"], task=ROPE)
        assert goals.pick == "rope" and goals.place == env.task.direction
        directions.add(goals.place)
    assert len(directions) >= 3  # four alignments, drawn uniformly


# ----------------------------------------------------------------------------- push
def test_push_path_follows_the_benchmark():
    start, end, yaw = push_path((0.4, 0.1), (0.4, 0.4))
    assert np.allclose(start, (0.4, 0.08, 0.005)) and np.allclose(end, (0.4, 0.35, 0.005))
    assert yaw == pytest.approx(np.pi / 2)
    with pytest.raises(ValueError, match="same point"):
        push_path((0.5, 0.0), (0.5, 0.0))


def test_push_moves_the_block_in_front_and_not_the_one_beside(env):
    env.reset(PILES[0], 10001, "test")
    blocks = env.task.goals[0].objects
    for i, block in enumerate(blocks[2:]):  # park the others in the far corner, out of the way
        teleport(env, block, (0.28 + 0.015 * (i % 6), 0.30 + 0.015 * (i // 6)), 0.005)
    front, beside = blocks[:2]
    teleport(env, front, (0.50, 0.0), 0.005)
    teleport(env, beside, (0.50, 0.12), 0.005)  # 12 cm off the line; the blade reaches 5 cm
    env.settle()
    before = positions(env, [beside])[0]
    _, _, _, info = env.step(Action(Pose((0.45, 0.0, 0.0)), Pose((0.70, 0.0, 0.0))))
    assert info["failure"] is None
    f = positions(env, [front])[0]
    # The blade stops 5 cm short of the end (0.65); at the benchmark's push speed (0.5 m/s at the
    # tip) the 1 g block slides on for a few cm, on the line.
    stop = 0.70 - PushConfig().end_back
    assert stop < f[0] < 0.71 and abs(f[1]) < 0.01, f
    assert np.linalg.norm(positions(env, [beside])[0] - before) < 0.001
    assert env.robot.tip_pose()[0][2] > 0.28  # lifted out of the agent's view again


def test_push_with_the_same_start_and_end_fails_the_step_only(env):
    env.reset(PILES[0], 10003, "test")
    _, reward, done, info = env.step(Action(Pose((0.5, 0.3, 0.0)), Pose((0.5, 0.3, 0.0))))
    assert "same point" in info["failure"] and reward == 0 and not done


def test_spatula_only_with_the_push_tasks(env):
    env.reset(PILES[0], 10001, "test")
    spatula = env.robot.tool_body
    assert env.robot.tool == "spatula" and spatula is not None and spatula not in env.objects
    tip, _ = env.robot.tip_pose()
    assert np.allclose(p.getBasePositionAndOrientation(spatula, physicsClientId=env.client)[0], tip, atol=0.002)
    for yaw in (0.0, 0.86, 2.5, -2.0):  # the blade faces the push direction: its normal (tool y) on the line
        _, _, push_yaw = push_path((0.5, 0.0), (0.5 + np.cos(yaw), np.sin(yaw)))
        with env.robot.posed(env.robot.ik((0.5, 0.2, 0.1), push_yaw)):
            quat = p.getBasePositionAndOrientation(spatula, physicsClientId=env.client)[1]
            normal = np.reshape(p.getMatrixFromQuaternion(quat), (3, 3))[:, 1]
        assert abs(normal[:2] @ [np.cos(yaw), np.sin(yaw)]) > 0.999, yaw
    env.reset(ROPE, 10001, "test")
    assert env.robot.tool == "suction" and env.robot.tool_body is None


# ----------------------------------------------------------------------------- rope
def test_rope_targets_accept_either_end_at_either_corner(env):
    env.reset(ROPE, 10001, "test")
    goal, task = env.task.goals[0], env.task
    targets = np.array([t.position for t in goal.targets])
    assert np.allclose(np.linalg.norm(np.diff(targets, axis=0), axis=1), L / N_BEADS)
    assert np.allclose(bead_targets((0, 0), (1, 0))[[0, -1], 0], [0.5 / N_BEADS, 1 - 0.5 / N_BEADS])
    assert np.linalg.norm(np.subtract(*np.array(CORNERS)[[0, 3]])) == pytest.approx(L * np.sqrt(2))
    for order in (targets, targets[::-1]):  # either end to either corner
        for bead, xyz in zip(goal.objects, order):
            teleport(env, bead, xyz[:2], 0.005)
        assert task.goal_score(env, goal) == 1.0
    for bead, xyz in zip(goal.objects, targets):  # 2.5 cm off: beyond pos_eps = 2 cm
        teleport(env, bead, xyz[:2] + [0.025, 0.0], 0.005)
    assert task.goal_score(env, goal) == 0.0


def test_rope_stays_connected_after_a_pick_and_place(env):
    env.reset(ROPE, 10003, "test")
    beads = env.task.goals[0].objects
    assert np.all(np.abs(bead_gaps(env.client, beads) - SPACING) < 0.002)
    action = oracle_action(env)
    before = positions(env, beads)
    _, reward, _, info = env.step(action)
    assert info["failure"] is None
    moved = np.linalg.norm(positions(env, beads) - before, axis=1)
    assert moved.max() > 0.05  # a bead was grasped and carried (and dragged its neighbours)
    assert np.all(np.abs(bead_gaps(env.client, beads) - SPACING) < 0.003)
    assert {color_name(env, b) for b in beads[1:-1]} == {"red"} and color_name(env, beads[0]) == "white"


# ----------------------------------------------------------------------------- replay
_GEOMETRY = {p.GEOM_BOX: "BoxGeometry", p.GEOM_SPHERE: "SphereGeometry", p.GEOM_CYLINDER: "CylinderGeometry"}
