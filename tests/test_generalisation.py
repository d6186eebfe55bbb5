"""The generalisation studies (paper Sec. IV-C) and the multi-table trick: the 12 poses are where
they should be, the seen / unseen split follows the seed, the 12 objects are words the bundled CLIP
knows and the oracle solves every one of them, the union of two tables' maps maps back to the
right table and a pose in its frame, and the studies are cells of the benchmark."""
import json

import numpy as np
import pybullet as p
import pytest
import torch

from gem_lite.clip import tiny_clip
from gem_lite.clip.backends import DEFAULT_BACKEND, load_backend
from gem_lite.errors import InputError
from gem_lite.experiments.report import write_report
from gem_lite.experiments.studies import object_curve, spatial_cells, spatial_curve, study_cells
from gem_lite.perception.geometry import DEFAULT_GRID, quat_to_yaw
from gem_lite.sim import evaluate, make_task
from gem_lite.sim.tasks.novel_object_in_box import target_object, held_out_objects, training_objects
from gem_lite.sim.tasks.object_set import OBJECT_NAMES, OBJECT_SET
from gem_lite.sim.tasks.spatial_mug_in_box import pose_index, seen_poses, study_poses
from gem_lite.training.multi_table import concat_tables, table_of, union_argmax
from gem_lite.models import maps_to_action

SPATIAL = "spatial-mug-in-box"


def mug_pose(env):
    body = env.task.goals[0].objects[0]
    pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=env.client)
    return np.array([pos[0], pos[1], quat_to_yaw(quat)])


@pytest.mark.parametrize("axis", ["translations", "rotations"])
def test_the_12_test_seeds_put_the_mug_on_the_12_poses(env, axis):
    expected = {"translations": [(x, y, 0.0) for x in (0.35, 0.5, 0.65) for y in (-0.38, -0.22, -0.06, 0.10)],
                "rotations": [(0.5, -0.14, np.pi * k / 6) for k in range(12)]}[axis]
    poses = study_poses(axis)
    assert np.allclose(poses, expected)  # written out here, not computed by the code under test
    spread = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=-1) + np.eye(12)
    assert (spread.min() > 0.14) if axis == "translations" else np.allclose(np.diff(poses[:, 2]), np.pi / 6)
    for k in range(12):
        env.reset(f"{SPATIAL}-{axis}-n6-s0", 10001 + 2 * k, "test")
        got = mug_pose(env)
        assert np.allclose(got[:2], expected[k][:2], atol=1e-3)
        assert abs(np.angle(np.exp(1j * (got[2] - expected[k][2])))) < 1e-3


def test_the_seen_poses_follow_the_subset_seed_and_are_nested():
    one, other = seen_poses("translations-n6-s0"), seen_poses("translations-n6-s1")
    assert len(one) == len(set(one)) == 6 and one != other  # another seed, another subset
    assert seen_poses("translations-n6-s0") == one  # deterministic
    assert set(seen_poses("translations-n1-s0")) < set(seen_poses("translations-n3-s0")) < set(one)
    assert seen_poses("rotations-n12-s3") == tuple(range(12))
    # training and validation seeds show only the seen poses, each equally often; test seeds all 12
    train = [pose_index("rotations-n3-s0", s, "train") for s in range(0, 24, 2)]
    assert sorted(train) == sorted(seen_poses("rotations-n3-s0") * 4)
    assert {pose_index("rotations-n3-s0", s, "val") for s in range(1, 40, 2)} == set(seen_poses("rotations-n3-s0"))
    assert sorted(pose_index("rotations-n3-s0", 10001 + 2 * i, "test") for i in range(12)) == list(range(12))


def test_a_training_episode_shows_a_seen_pose(env):
    variant = "translations-n3-s2"
    for seed in (0, 2, 4, 6):
        env.reset(f"{SPATIAL}-{variant}", seed, "train")
        k = pose_index(variant, seed, "train")
        assert k in seen_poses(variant)
        assert np.allclose(mug_pose(env)[:2], study_poses("translations")[k, :2], atol=1e-3)


def test_bad_study_variants_are_refused_with_the_rule():
    for bad in ("translations-n13-s0", "sideways-n6-s0", "translations-6"):
        with pytest.raises(InputError, match="N training poses of 12"):
            make_task(f"{SPATIAL}-{bad}")
    with pytest.raises(InputError, match="N training objects of 12"):
        make_task("novel-object-in-box-n0-s0")


def test_every_object_name_is_in_the_bundled_clip_vocabulary():
    known = load_backend("tiny-sim", "cpu").known_words
    assert len(OBJECT_SET) == len(set(OBJECT_NAMES)) == 12
    for name in OBJECT_NAMES:
        sentence = make_task("novel-object-in-box-n12-s0").template.format(obj=name)
        assert not [w for w in tiny_clip.words(sentence) if w not in known], sentence
    assert [w for w in tiny_clip.words("pick the teapot") if w not in known] == ["teapot"]  # mutation control


def test_train_and_test_objects_split_the_set_by_the_seed():
    for n in (3, 6, 9):
        train, test = training_objects(f"n{n}-s0"), held_out_objects(f"n{n}-s0")
        assert len(train) == n and set(train) | set(test) == set(range(12)) and not set(train) & set(test)
    assert training_objects("n6-s0") != training_objects("n6-s1")
    assert held_out_objects("n12-s0") == tuple(range(12))  # nothing unseen left: tested on all
    assert {target_object("n3-s0", 10001 + 2 * i, "test") for i in range(9)} == set(held_out_objects("n3-s0"))
    assert {target_object("n3-s0", s, "train") for s in range(0, 12, 2)} == set(training_objects("n3-s0"))


def test_the_oracle_solves_every_object_on_10_seeds(env):
    """Every object of the set as the named one (n12: test seeds name all 12 in turn) on 10 seeds each."""
    result = evaluate(None, "novel-object-in-box-n12-s0", "test", 120, env=env, progress=False)
    named = [target_object("n12-s0", s, "test") for s in result.seeds]
    for i in range(12):
        rewards = [r for r, k in zip(result.rewards, named) if k == i]
        assert len(rewards) == 10 and 100 * np.mean(rewards) >= 99, (OBJECT_NAMES[i], rewards)


def test_the_union_of_two_tables_maps_back_to_the_target_table_and_its_frame():
    h, w = DEFAULT_GRID.shape
    union = torch.zeros(16, h, 2 * w)
    union[5, 40, w + 30] = 3.0  # the peak: table 1, its own column 30, bin 5
    union[2, 100, 60] = 2.0  # a lower one on table 0
    assert union_argmax(union, w) == (1, (40, 30, 5))
    assert union_argmax(union, w, table=0) == (0, (100, 60, 2))
    assert table_of(w + 30, w, 2) == (1, 30)
    # the pose is in table 1's frame: column 30 of its grid, not column w + 30 of a double-wide grid
    heightmap = np.zeros((h, w), np.float32)
    action = maps_to_action(union[..., w:], union[..., w:], heightmap, DEFAULT_GRID)
    x, y = DEFAULT_GRID.pix_to_xy(40, 30)
    assert np.allclose(action.pick.position[:2], (x, y))
    # mutation control: move the peak to table 0 and the answer follows it
    union[5, 40, w + 30] = 0.0
    union[5, 40, 30] = 3.0
    assert union_argmax(union, w) == (0, (40, 30, 5))
    with pytest.raises(InputError, match="whole number of tables"):
        union_argmax(torch.zeros(1, h, w + 1), w)


def test_concat_tables_puts_tables_side_by_side_and_shares_the_text():
    a = {"rgbd": torch.zeros(4, 8, 6), "relevancy": torch.zeros(2, 8, 6), "text": torch.ones(2, 3)}
    b = {"rgbd": torch.ones(4, 8, 6), "relevancy": torch.ones(2, 8, 6), "text": torch.ones(2, 3)}
    union = concat_tables([a, b])
    assert union["rgbd"].shape == (4, 8, 12) and union["relevancy"][:, :, 6:].eq(1).all()
    assert union["rgbd"][:, :, :6].eq(0).all() and union["text"].shape == (2, 3)
    with pytest.raises(InputError, match="same top-down grid"):
        concat_tables([a, {**b, "rgbd": torch.zeros(4, 8, 5)}])


def _record(cell, episodes: list[dict]) -> dict:
    """A cell record as ``runner.run_cell`` writes it, costing 1 + 60 + 24 CPU-s at load 1.5 to 2.5."""
    return {"name": cell.name, "cell": json.loads(json.dumps(cell.to_dict())), "commit": "abc",
            "collect": {"cpu_s": 1.0}, "train": {"cpu_s": 60.0}, "eval": {"cpu_s": 24.0}, "episodes": episodes,
            "machine": {"torch_threads": 1, "load_average_start": 1.5, "load_average_end": 2.5}}


def test_the_studies_are_cells_and_their_curves_split_seen_from_unseen():
    assert len(study_cells("spatial")) == 3 * 2 * 4  # models x axes x pose counts, one subset seed
    assert len(study_cells("objects")) == 3 * 4 * 2  # models x n_train x two subset seeds
    cell = next(c for c in spatial_cells() if c.model == "gem" and c.train_tasks[0].endswith("translations-n3-s0"))
    assert cell.demos == 3 and cell.eval_tasks == cell.train_tasks
    seen = set(seen_poses("translations-n3-s0"))
    seeds = [10001 + 2 * i for i in range(24)]
    record = _record(cell, [{"task": cell.eval_tasks[0], "seed": s, "cpu_s": 1.0, "reward": float(pose_index(
        "translations-n3-s0", s, "test") in seen)} for s in seeds])
    row = next(r for r in spatial_curve({cell.name: record}) if r["model"] == "gem")
    assert row["seen"] == 100.0 and row["unseen"] == 0.0 and row["episodes"] == (6, 18)
    assert row["cpu_s"] == 85.0 and row["threads"] == [1] and row["load"] == [1.5, 2.5]
    assert object_curve({cell.name: record}) == []  # a spatial record is no object-study point
    draws = [c for c in study_cells("objects") if c.model == "gem" and c.train_tasks[0].split("-")[-2] == "n3"]
    records = {c.name: _record(c, [{"task": c.eval_tasks[0], "seed": 10001, "cpu_s": 1.0, "reward": r}])
               for c, r in zip(draws, (1.0, 0.0))}
    (row,) = object_curve(records)  # both subset seeds of n_train = 3 pool into one point
    assert row["cells"] == 2 and row["episodes"] == 2 and row["score"] == 50.0 and row["cpu_s"] == 170.0


def test_the_report_draws_the_study_curves_from_the_records(tmp_path):
    cells = [c for c in spatial_cells() if c.train_tasks[0].endswith(("rotations-n1-s0", "rotations-n12-s0"))]
    for cell in cells:
        variant = cell.train_tasks[0][len(SPATIAL) + 1:]
        seen = set(seen_poses(variant))
        episodes = [{"task": cell.eval_tasks[0], "seed": 10001 + 2 * i, "steps": 1, "cpu_s": 1.0,
                     "reward": float(pose_index(variant, 10001 + 2 * i, "test") in seen)} for i in range(24)]
        record = _record(cell, episodes)
        (tmp_path / "cells").mkdir(exist_ok=True)
        (tmp_path / "cells" / f"{cell.name}.json").write_text(json.dumps(record))
    text = write_report(tmp_path).read_text()
    assert (tmp_path / "study_spatial.png").read_bytes().startswith(b"\x89PNG")
    assert (tmp_path / "study_objects.png").read_bytes().startswith(b"\x89PNG")
    assert "| GEM | rotations | 1 | 100.0 | 0.0 | 2 / 22 |" in text  # one pose seen twice, 11 unseen twice
    assert f"| GEM | rotations | 12 | 100.0 | - | 24 / 0 | {DEFAULT_BACKEND} | 1.4 | 1 | 1.5-2.5 |" in text  # 85 CPU-s
    assert "Multi-table: not run yet." in text and "| spatial | 24 | 6 | 18 |" in text


def test_the_other_tables_never_hold_the_named_object():
    from gem_lite.experiments.multi_table import reset_tables
    from gem_lite.sim.env import Environment

    envs = [Environment(), Environment()]
    try:
        for seed in (10001, 10003):
            target, seeds = reset_tables(envs, "pick-object-part-in-box-seen-colors", seed)
            named = envs[target].labels[envs[target].task.goals[0].objects[0]]
            assert seeds[target] == seed and len(set(seeds)) == 2
            assert [named in env.labels.values() for env in envs] == [k == target for k in range(2)]
    finally:
        for env in envs:
            env.close()


def test_one_replay_page_holds_both_tables_shifted(env):
    from gem_lite.sim.env import Environment
    from gem_lite.viz.recorder import MeshcatRecorder, combined_html, decode_commands

    with Environment() as other:
        env.reset("spatial-mug-in-box-rotations-n12-s0", 10001, "test")
        other.reset("spatial-mug-in-box-rotations-n12-s0", 10003, "test")
        recorders = [MeshcatRecorder(e.client, root=f"table{k}") for k, e in enumerate((env, other))]
        for r in recorders:
            r.capture()
        page = combined_html(recorders, [(0, 0, 0), (0, 1.2, 0)])
    commands = decode_commands(page)
    shifts = {c["path"]: c["matrix"] for c in commands if c["path"] in ("/meshcat/table0", "/meshcat/table1")}
    assert np.allclose(np.reshape(shifts["/meshcat/table1"], (4, 4)).T[:3, 3], (0, 1.2, 0))
    groups = {c["path"].split("/")[2] for c in commands if c["path"].startswith("/meshcat/table")}
    assert groups == {"table0", "table1"}
    with pytest.raises(InputError, match="distinct roots"):
        combined_html([recorders[0], recorders[0]], [(0, 0, 0), (0, 1, 0)])
