"""The simulator: oracle success, determinism, observations, colour splits, bad input, leaks."""
import contextlib

import numpy as np
import pybullet as p
import pytest
from helpers import color_name

from gem_lite.perception.action import Action, Pose
from gem_lite.sim import Environment, make_task, task_names
from gem_lite.sim.colors import EVAL_COLORS, TRAIN_COLORS
from gem_lite.sim.env import SceneError
from gem_lite.sim.oracle import oracle_action
from gem_lite.sim.rollout import Oracle, run_episode

VARIANTS = ["put-block-in-bowl-seen-colors", "put-block-in-bowl-unseen-colors"]


def test_same_seed_same_scene_demo_and_observation(env):
    def run():
        record = run_episode(env, Oracle(env), VARIANTS[1], 10007, "test", keep_observations=True)
        return record
    a, b = run(), run()
    assert [i["instruction"] for i in a.infos] == [i["instruction"] for i in b.infos]
    assert a.infos[0]["objects"] == b.infos[0]["objects"]
    assert [x.to_dict() for x in a.actions] == [x.to_dict() for x in b.actions]
    for oa, ob in zip(a.observations, b.observations):
        assert np.array_equal(oa.top_down.colormap, ob.top_down.colormap)
        assert all(np.array_equal(va.depth, vb.depth) for va, vb in zip(oa.views, ob.views))
    other = run_episode(env, Oracle(env), VARIANTS[1], 10009, "test")
    assert other.infos[0]["objects"] != a.infos[0]["objects"]


def test_run_episode_runs_each_episode_inside_the_policys_episode_context(env):
    class Scoped(Oracle):  # the oracle, recording when it acts and when an episode's context is open
        def __init__(self, env):
            super().__init__(env)
            self.events, self.open = [], False

        @contextlib.contextmanager
        def episode(self):
            self.events.append("enter")
            self.open = True
            yield
            self.open = False
            self.events.append("exit")

        def __call__(self, obs, info):
            self.events.append("act" if self.open else "act outside")
            return super().__call__(obs, info)

    policy = Scoped(env)
    for seed in (10001, 10003):
        run_episode(env, policy, VARIANTS[0], seed, "test")
    assert "act outside" not in policy.events and policy.events.count("act") >= 2
    assert [e for e in policy.events if e != "act"] == ["enter", "exit"] * 2  # once per episode, closed


def test_fused_heightmap_matches_known_heights(env):
    obs, info = env.reset(VARIANTS[0], 10001, "test")
    top = obs.top_down
    for block in info["pick_bodies"]:  # 4 cm blocks: top face at 0.04 m
        pos = np.array(info["objects"][block]["position"])
        u, v = top.grid.xy_to_pix(pos[0], pos[1])
        assert abs(top.heightmap[u, v] - 0.04) < 0.001
        assert top.segmentation[u, v] == block
    for bowl in info["place_bodies"]:  # bowls: floor near 0, rim at 0.035 m, 6 cm from the centre
        pos = np.array(info["objects"][bowl]["position"])
        u, v = top.grid.xy_to_pix(pos[0], pos[1])
        assert top.heightmap[u, v] < 0.006
        rim = top.heightmap[(top.segmentation == bowl)].max()
        assert abs(rim - 0.035) < 0.002
    empty = top.segmentation == env.workspace
    assert empty.mean() > 0.5 and np.abs(top.heightmap[empty] - 0.0005).max() < 0.001
    assert (top.colormap.sum(-1) > 0).mean() > 0.999  # the three views cover the whole grid


def test_views_back_project_onto_true_object_positions(env):
    obs, info = env.reset(VARIANTS[0], 10003, "test")
    block = info["pick_bodies"][0]
    true = np.array(info["objects"][block]["position"])
    for view in obs.views:
        pts = view.points()[(view.segmentation == block)]
        top = pts[pts[:, 2] > 0.039]
        assert len(top) > 10, view.camera.name
        assert np.linalg.norm(top[:, :2].mean(0) - true[:2]) < 0.002, view.camera.name


@pytest.mark.parametrize("task,split,palette", [
    ("put-block-in-bowl-unseen-colors", "test", EVAL_COLORS),
    ("put-block-in-bowl-unseen-colors", "train", TRAIN_COLORS),
    ("put-block-in-bowl-seen-colors", "test", TRAIN_COLORS),
])
def test_colour_split_is_respected(env, task, split, palette):
    used = set()
    for seed in range(10001 if split == "test" else 0, 10001 + 40 if split == "test" else 40, 2):
        _, info = env.reset(task, seed, split)
        names = {color_name(env, b) for b in info["pick_bodies"] + info["place_bodies"]}
        assert names <= set(palette), (seed, names)
        assert all(n in info["instruction"] for n in names)
        used |= names
    if palette is EVAL_COLORS:
        assert used & {"orange", "purple", "pink", "white"}  # truly unseen colours do appear


def test_distractors_and_template(env):
    _, info = env.reset(VARIANTS[0], 4, "train")
    goal_bodies = set(info["pick_bodies"]) | set(info["place_bodies"])
    assert len(set(info["objects"]) - goal_bodies) == 6
    assert info["instruction"].startswith("put the ") and info["instruction"].endswith(" bowl")
    assert info["max_steps"] == len(info["pick_bodies"]) + 1


def test_action_outside_workspace_fails_the_step_not_the_episode(env):
    obs, info = env.reset(VARIANTS[0], 10005, "test")
    bad = Action(Pose((1.5, 0.0, 0.02)), Pose((0.5, 0.0, 0.02)))
    obs, reward, done, info = env.step(bad)
    assert reward == 0 and "outside the workspace" in info["failure"]
    if not done:  # the episode goes on and the oracle can still act
        obs, reward, done, info = env.step(oracle_action(env))
        assert info["failure"] is None and reward > 0
    nan = Action(Pose((np.nan, 0.0, 0.0)), Pose((0.5, 0.0, 0.0)))
    env.reset(VARIANTS[0], 10005, "test")
    assert "finite" in env.step(nan)[3]["failure"]


def test_unreachable_pose_has_no_ik_solution(env):
    env.reset(VARIANTS[0], 10001, "test")
    assert env.robot.ik((1.6, 0.0, 0.05), 0.0) is None
    assert env.robot.ik((0.5, 0.0, 0.05), 0.0) is not None


def test_slow_moves_get_a_proportional_step_budget(env):
    """A 2.5 rad move at the rope's carry speed (0.001 rad/step) needs 2500 steps, more than the
    2400 a default-speed move gets; it must arrive, not time out."""
    env.reset(VARIANTS[0], 10001, "test")
    robot = env.robot
    target = robot.joint_positions() + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.5])  # the last wrist joint
    n0 = env.sim_steps
    assert robot.movej(target, env.step_simulation, speed=0.001)
    assert 2400 < env.sim_steps - n0 < 2700 and np.abs(robot.joint_positions() - target).max() < 0.01


def test_missed_pick_grasps_nothing(env):
    obs, info = env.reset(VARIANTS[0], 10001, "test")
    before = info["objects"]
    # Far corner of the table: the oracle scenes leave it empty for this seed (checked below).
    empty = Action(Pose((0.27, -0.48, 0.0)), Pose((0.5, 0.0, 0.0)))
    assert all(np.hypot(o["position"][0] - 0.27, o["position"][1] + 0.48) > 0.1 for o in before.values())
    obs, reward, done, info = env.step(empty)
    assert reward == 0 and info["failure"] is None and env.robot.held is None


def test_unknown_names_list_the_valid_ones(env):
    with pytest.raises(ValueError, match="valid tasks: .*put-block-in-bowl-seen-colors"):
        make_task("put-block-in-a-bowl")
    with pytest.raises(ValueError, match="valid variants: seen-colors, unseen-colors"):
        make_task("put-block-in-bowl-fancy-colors")
    with pytest.raises(ValueError, match="valid splits"):
        env.reset(VARIANTS[0], 0, "training")
    assert "put-block-in-bowl-unseen-colors" in task_names()


def test_step_after_done_and_before_reset_is_an_error():
    with Environment() as e:
        with pytest.raises(RuntimeError, match="reset"):
            e.step(Action(Pose((0.5, 0, 0)), Pose((0.5, 0, 0))))
        e.reset(VARIANTS[0], 10001, "test")
        while not e.done:
            e.step(oracle_action(e))
        with pytest.raises(RuntimeError, match="episode is over"):
            e.step(oracle_action(e) if e.task.goals else Action(Pose((0.5, 0, 0)), Pose((0.5, 0, 0))))


def test_no_free_space_raises_with_the_seed(env):
    env.reset(VARIANTS[0], 10001, "test")
    with pytest.raises(SceneError, match="seed 10001"):
        for _ in range(100):  # fill the table with 12 cm bowls until nothing fits
            xy, yaw = env.random_pose(0.12, env.rng)
            env.register(p.createMultiBody(0, -1, -1, [*xy, 0], physicsClientId=env.client), 0.06, movable=False)


def test_many_environments_leak_no_connections():
    clients = []
    for _ in range(25):
        e = Environment()
        e.reset(VARIANTS[0], 10001, "test")
        clients.append(e.client)
        e.close()
        e.close()  # idempotent
    assert not any(p.isConnected(c) for c in clients)
    e = Environment()
    client = e.client
    del e  # garbage-collected environments disconnect too
    import gc
    gc.collect()
    assert not p.isConnected(client)


def test_camera_noise_is_seeded_and_leaves_the_scene_alone():
    from gem_lite.sim import EnvConfig
    with Environment(EnvConfig(noise=True)) as noisy, Environment() as clean:
        a, info_a = noisy.reset(VARIANTS[0], 10001, "test")
        b, _ = noisy.reset(VARIANTS[0], 10001, "test")
        c, info_c = clean.reset(VARIANTS[0], 10001, "test")
    assert np.array_equal(a.views[0].rgb, b.views[0].rgb)  # same seed, same noise
    diff = a.views[0].depth - c.views[0].depth
    assert 0.002 < diff.std() < 0.004  # N(0, 3 mm)
    assert info_a["objects"] == info_c["objects"]  # noise draws do not change the scene


def test_zone_metric_counts_box_points_inside_the_zone(env):
    """A 4 cm block has 8 grid points; moving it half out of a zone leaves half of them inside."""
    import pybullet as p
    from gem_lite.sim.tasks import Goal, Target, Zone, box_points

    env.reset("put-block-in-bowl-seen-colors", 10001, "test")
    block = env.task.goals[0].objects[0]
    pts = box_points((0.04, 0.04, 0.04))
    assert pts.shape == (8, 3)
    zone = Zone(Target((0.5, 0.0, 0.0), np.pi / 2), (0.10, 0.20))  # rotated: 20 cm along world x
    goal = Goal((block,), (0.0,), (zone.pose,), np.ones((1, 1), bool), "pack", metric="zone", zone=zone,
                points=(pts,))
    place = lambda x, y: p.resetBasePositionAndOrientation(block, (x, y, 0.02), (0, 0, 0, 1),
                                                           physicsClientId=env.client)
    place(0.58, 0.0)  # inside along x only because the zone is turned by 90 degrees
    assert env.task.zone_fraction(env, goal) == 1.0
    place(0.5, 0.05)  # points at y = 0.03 (inside) and 0.05 (on the 5 cm edge: outside)
    assert env.task.zone_fraction(env, goal) == 0.5
    place(0.5, 0.2)
    assert env.task.zone_fraction(env, goal) == 0.0
    capped = Zone(zone.pose, zone.size, zmax=0.01)  # points at z = 0.0 and 0.02: the upper half is out
    place(0.5, 0.0)
    assert env.task.zone_fraction(env, Goal((block,), (0.0,), (zone.pose,), np.ones((1, 1), bool), "pack",
                                            metric="zone", zone=capped, points=(pts,))) == 0.5
    with pytest.raises(ValueError, match="zone goal needs"):
        Goal((block,), (0.0,), (zone.pose,), np.ones((1, 1), bool), "pack", metric="zone")
