"""The command line end to end (subprocess-free: ``main`` is called in-process)."""
import json
import re

import pybullet as p
import pytest

from gem_lite.cli import main
from gem_lite.sim import Environment
from gem_lite.viz.recorder import decode_commands

TASK = "put-block-in-bowl-unseen-colors"


def test_tasks_lists_every_variant(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert "put-block-in-bowl-seen-colors" in out and "put-block-in-bowl-unseen-colors" in out
    assert "packing-shapes" in out and "separating-piles-full" in out and "align-rope" in out


def test_oracle_writes_per_episode_records(tmp_path, capsys):
    path = tmp_path / "oracle.json"
    assert main(["oracle", "--task", TASK, "--split", "test", "--episodes", "2", "--first-seed", "20001",
                 "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    assert [e["seed"] for e in report["episodes"]] == [20001, 20003]
    assert report["score"] == pytest.approx(100 * sum(e["total_reward"] for e in report["episodes"]) / 2)
    assert "score" in capsys.readouterr().out


def test_oracle_runs_a_multi_step_task(tmp_path):
    path = tmp_path / "oracle.json"
    assert main(["oracle", "--task", "stack-block-pyramid-seq-unseen-colors", "--episodes", "1", "--json", str(path)]) == 0
    episode = json.loads(path.read_text())["episodes"][0]
    assert len(episode["rewards"]) == 6 and episode["total_reward"] == pytest.approx(1.0)


def test_bad_task_is_a_clean_error(capsys):
    assert main(["oracle", "--task", "put-blocks-in-bowls", "--episodes", "1"]) == 2
    assert "valid tasks" in capsys.readouterr().err


def test_collect_then_replay_html_shows_every_visual_shape(tmp_path):
    data, html = tmp_path / "data", tmp_path / "replay.html"
    assert main(["collect", "--task", TASK, "--split", "train", "--n", "1", "--data", str(data)]) == 0
    assert main(["replay", "--task", TASK, "--split", "train", "--data", str(data), "--episode", "0",
                 "--html", str(html)]) == 0
    page = html.read_text()
    objects = [c for c in decode_commands(page) if c["type"] == "set_object"]
    animations = [c for c in decode_commands(page) if c["type"] == "set_animation"]
    seed = int(next((data / f"{TASK}-train").glob("[0-9]*.json")).stem)
    with Environment() as env:  # count the visual shapes of the same scene independently
        env.reset(TASK, seed, "train")
        n_shapes = sum(len(p.getVisualShapeData(b, physicsClientId=env.client))
                       for b in range(p.getNumBodies(physicsClientId=env.client)))
    assert len(objects) == n_shapes
    assert len(animations) == 1
    assert not re.search(r"""(src|href)\s*=\s*["']https?:""", page)  # self-contained: loads nothing
    assert main(["replay", "--task", TASK, "--split", "train", "--data", str(data), "--episode", "5",
                 "--html", str(html)]) != 0
