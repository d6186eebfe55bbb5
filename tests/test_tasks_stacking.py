"""The stacking, Hanoi, box-packing and mug-by-handle tasks: colour splits, the handle rule,
instruction parsing, and the helpers they rest on (oracle success, determinism and replays:
``test_tasks.py``)."""
import numpy as np
import pytest
from helpers import color_name

from gem_lite.perception.action import Action, Pose
from gem_lite.perception.geometry import wrap_angle
from gem_lite.relevancy.language import parse_instruction
from gem_lite.sim import EnvConfig, Environment, SceneError, oracle_action
from gem_lite.sim.assets import MUG_HEIGHT, MUG_RADIUS, MUG_WALL
from gem_lite.sim.colors import EVAL_COLORS, TRAIN_COLORS
from gem_lite.sim.tasks.packing_boxes_pairs import MARGIN, MIN_DIM, kd_split
from gem_lite.sim.tasks.pick_object_part_in_box import HANDLE
from gem_lite.sim.tasks.stack_block_pyramid_seq import PLACES
from gem_lite.sim.tasks.task import world_to_object
from gem_lite.sim.tasks.towers_of_hanoi_seq import ROD_NAMES, SOLUTION, hanoi_moves

TASKS_A = ["stack-block-pyramid-seq", "towers-of-hanoi-seq", "packing-boxes-pairs", "pick-object-part-in-box"]
VARIANTS = [f"{t}-{v}" for t in TASKS_A for v in ("seen-colors", "unseen-colors")]
MUG = "pick-object-part-in-box-seen-colors"


def goal_objects(env) -> list[int]:
    """Every body some goal of the episode moves (call right after reset: all goals are there)."""
    return sorted({b for g in env.task.goals for b in g.objects})


@pytest.mark.parametrize("task,split,palette", [(f"{t}-unseen-colors", "test", EVAL_COLORS) for t in TASKS_A]
                         + [(f"{t}-seen-colors", "test", TRAIN_COLORS) for t in TASKS_A]
                         + [("towers-of-hanoi-seq-unseen-colors", "train", TRAIN_COLORS)])
def test_goal_objects_take_the_split_colours(env, task, split, palette):
    used = set()
    for seed in range(10001 if split == "test" else 0, (10001 if split == "test" else 0) + 16, 2):
        env.reset(task, seed, split)
        names = {color_name(env, b) for b in goal_objects(env)}
        assert names <= set(palette), (seed, names)
        instructions = " ".join(g.instruction for g in env.task.goals)
        assert all(n in instructions for n in names), (seed, names, instructions)
        used |= names
    if palette is EVAL_COLORS:
        assert used & {"orange", "purple", "pink", "white"}  # truly unseen colours do appear


def test_mug_counts_only_when_carried_by_its_handle(env):
    env.reset(MUG, 10001, "test")
    goal = env.task.goals[0]
    mug, zone = goal.objects[0], goal.zone
    pos, yaw = env.task.object_pose(env, mug)
    rim = np.array([-(MUG_RADIUS - MUG_WALL / 2), 0.0, MUG_HEIGHT])  # on the rim, opposite the handle
    rot = lambda a: np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    pick = pos + rot(yaw) @ rim
    place = np.asarray(zone.pose.position) + rot(zone.pose.yaw) @ rim  # mug centred in the box
    place[2] = pick[2] + 0.03
    action = Action(Pose(tuple(pick), 0.0), Pose(tuple(place), float(wrap_angle(zone.pose.yaw - yaw))))
    _, reward, done, info = env.step(action)
    assert env.task.grasp_on_part is False and info["failure"] is None
    assert env.task.zone_fraction(env, goal) == 1.0  # the mug did land in the box ...
    assert reward == 0 and env.task.total_reward == 0 and not done  # ... but carried by its body

    env.reset(MUG, 10001, "test")
    action = oracle_action(env)
    assert HANDLE.contains(world_to_object(env.client, mug, np.array([action.pick.position])))[0]
    _, reward, done, info = env.step(action)
    assert env.task.grasp_on_part is True
    assert reward == pytest.approx(1.0) and done and info["instruction"] == env.task.completion


def expected_phrases(env, task: str) -> list[tuple[str, str]]:
    """(pick, place) phrases of every goal, built from the scene's colours, not from the instructions."""
    c = env.task.colors
    if task.startswith("stack-block-pyramid"):
        names = {f"c{i}": k for i, k in enumerate(c["blocks"])}
        return [(f"{c['blocks'][i]} block", PLACES[i].format(**names)[len("the "):]) for i in range(6)]
    if task.startswith("towers-of-hanoi"):
        return [(f"{c['rings'][ring]} ring", ROD_NAMES[rod]) for ring, rod in SOLUTION]
    if task.startswith("packing-boxes-pairs"):
        return [(" and ".join(c["pick"]) + " block", "brown box")]
    return [(f"{c['pick']} mug", "brown box")]


@pytest.mark.parametrize("task", [f"{t}-seen-colors" for t in TASKS_A])
def test_instructions_parse_into_the_pick_and_place_phrases(env, task):
    env.reset(task, 10001, "test")
    parsed = [parse_instruction(g.instruction, task=task) for g in env.task.goals]
    assert [(g.pick, g.place) for g in parsed] == expected_phrases(env, task)
    assert [parse_instruction(g.instruction).task for g in env.task.goals] == \
        [parsed[0].task] * len(parsed)  # the free parse finds the same template


def test_scene_that_cannot_be_placed_raises_with_the_seed():
    with Environment(EnvConfig(spawn_tries=1)) as e:  # one draw per object: some box must collide
        with pytest.raises(SceneError, match="seed 10001"):
            e.reset("packing-boxes-pairs-seen-colors", 10001, "test")


def test_hanoi_solution_is_the_benchmark_sequence_and_legal():
    assert SOLUTION == ((0, 2), (1, 1), (0, 1), (2, 2), (0, 0), (1, 2), (0, 2))
    for n in (3, 4, 5):
        rods = [list(range(n - 1, -1, -1)), [], []]  # each rod lists its rings bottom to top
        for ring, rod in hanoi_moves(n):
            source = next(r for r in rods if r and r[-1] == ring)  # only a top ring can move
            assert not rods[rod] or rods[rod][-1] > ring  # never onto a smaller ring
            rods[rod].append(source.pop())
        assert rods[2] == list(range(n - 1, -1, -1)) and len(hanoi_moves(n)) == 2 ** n - 1


def test_rings_have_holes_and_rest_around_the_rod(env):
    env.reset("towers-of-hanoi-seq-seen-colors", 10001, "test")
    rings = [env.task.goals[i].objects[0] for i in (0, 1, 3)]  # rings 0, 1, 2 (first moves)
    z = [env.task.object_pose(env, r)[0][2] for r in rings]
    # Tile top at 0.01, rings 1 cm thick: stacked largest first down the 5 cm rod (a disk without a
    # hole would rest on the rod's top at 0.06).
    np.testing.assert_allclose(z, [0.035, 0.025, 0.015], atol=0.002)


def test_the_oracle_carries_a_round_ring_unturned_and_turns_a_block(env):
    """A ring is round and its goal ignores yaw: place yaw = pick yaw and the grasp offset keeps its
    world direction, and the ring still lands on its rod. Control: a pyramid block (symmetry pi/2)
    is turned onto its slot's yaw, so the rule does not simply never turn."""
    env.reset("towers-of-hanoi-seq-seen-colors", 10001, "test")
    goal = env.task.goals[0]
    ring_xy = env.task.object_pose(env, goal.objects[0])[0][:2]
    action = oracle_action(env)
    assert action.place.yaw == action.pick.yaw
    offset = np.subtract(action.pick.position[:2], ring_xy)
    rod = np.asarray(goal.targets[0].position[:2])
    np.testing.assert_allclose(np.subtract(action.place.position[:2], rod), offset, atol=1e-9)
    assert np.linalg.norm(offset) > 0.01  # an off-centre grasp: a turn would have moved the place
    _, reward, _, _ = env.step(action)
    assert reward == pytest.approx(1 / 7)

    env.reset("stack-block-pyramid-seq-seen-colors", 10001, "test")
    goal = env.task.goals[0]
    _, block_yaw = env.task.object_pose(env, goal.objects[0])
    action = oracle_action(env)
    turn = wrap_angle(action.place.yaw - action.pick.yaw)
    assert abs(turn) > np.radians(1)
    assert turn == pytest.approx(wrap_angle(goal.targets[0].yaw - block_yaw), abs=1e-9)


def test_kd_split_tiles_the_container_with_margins():
    rng = np.random.default_rng(0)
    for _ in range(50):
        size = np.array([*rng.uniform(0.05, 0.3, 2), 0.05])
        lo, hi = np.array([MARGIN, MARGIN, 0]), size - [MARGIN, MARGIN, 0]
        leaves = kd_split(lo, hi, rng)
        area = sum(np.prod((b - a)[:2]) for a, b in leaves)
        for i, (a, b) in enumerate(leaves):
            assert np.all(a >= lo - 1e-12) and np.all(b <= hi + 1e-12)
            side = (b - a)[:2]
            assert np.all(side <= 2 * MIN_DIM)
            assert np.all(side >= np.minimum(MIN_DIM - MARGIN / 2, (hi - lo)[:2]) - 1e-12)
            for a2, b2 in leaves[i + 1:]:  # disjoint, at least MARGIN apart along some axis
                gap = np.maximum(a2[:2] - b[:2], a[:2] - b2[:2])
                assert gap.max() >= MARGIN - 1e-12
        assert area <= np.prod((hi - lo)[:2]) + 1e-12
