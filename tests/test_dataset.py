"""Demonstration storage: atomic writes, resume, corrupt files, seeds."""
import json
import os

import numpy as np
import pytest

from gem_lite.io import atomic_write_bytes
from gem_lite.sim.dataset import episode_dir, load_episode, load_episodes
from gem_lite.sim.rollout import collect
from gem_lite.sim.seeds import split_seeds

TASK = "put-block-in-bowl-seen-colors"


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    collect(TASK, "train", 2, root, progress=False)
    return root


def test_seed_scheme():
    assert split_seeds("train", 3) == [0, 2, 4]
    assert split_seeds("val", 3) == [1, 3, 5]
    assert split_seeds("test", 3) == [10001, 10003, 10005]
    assert split_seeds("test", 2, first_seed=20001) == [20001, 20003]
    with pytest.raises(ValueError, match="below 10000"):
        split_seeds("val", 5001)
    with pytest.raises(ValueError, match="valid splits"):
        split_seeds("dev", 1)


def test_collected_episodes_are_complete_and_successful(data):
    episodes = load_episodes(episode_dir(data, TASK, "train"))
    assert len(episodes) == 2
    for ep in episodes:
        assert ep.seed % 2 == 0 and ep.meta["total_reward"] > 0.99
        t = len(ep) + 1
        assert ep.arrays["colormap"].shape == (t, 320, 160, 3) and ep.arrays["colormap"].dtype == np.uint8
        assert ep.arrays["view_depth"].shape == (t, 3, 240, 320)
        obs = ep.observation(0)
        assert obs.views[0].camera.name == "front" and obs.top_down.heightmap.max() > 0.03
        assert len(ep.meta["instructions"]) == len(ep) and ep.meta["instructions"][0].startswith("put the")


def test_collection_resumes_after_the_last_seed(data):
    folder = episode_dir(data, TASK, "train")
    before = {p.name: p.stat().st_mtime_ns for p in folder.glob("[0-9]*.json")}
    last = json.loads((folder / "attempts.json").read_text())["last_seed"]
    paths = collect(TASK, "train", 3, data, progress=False)
    assert len(paths) == 3
    new = [p for p in paths if p.name not in before]
    assert len(new) == 1 and int(new[0].stem) > last
    assert all(folder.joinpath(n).stat().st_mtime_ns == t for n, t in before.items())  # untouched
    assert collect(TASK, "train", 3, data, progress=False) == paths  # nothing more to do


def test_corrupt_episode_is_skipped_with_a_warning(data, tmp_path):
    src = episode_dir(data, TASK, "train")
    folder = tmp_path / f"{TASK}-train"
    folder.mkdir()
    for p in sorted(src.glob("[0-9]*"))[:4]:  # two episodes: npz + json each
        (folder / p.name).write_bytes(p.read_bytes())
    first = sorted(folder.glob("*.npz"))[0]
    first.write_bytes(first.read_bytes()[:1000])  # truncated, as after a crash without atomic writes
    with pytest.warns(UserWarning, match=first.stem):
        episodes = load_episodes(folder)
    assert len(episodes) == 1 and episodes[0].path.stem != first.stem
    with pytest.raises(ValueError, match="corrupt"):
        load_episode(first.with_suffix(".json"))
    with pytest.raises(ValueError, match="only 1 valid"):
        with pytest.warns(UserWarning):
            load_episodes(folder, n=2)


def test_missing_dataset_names_the_folder_and_the_fix(tmp_path):
    with pytest.raises(FileNotFoundError, match="gem-lite collect"):
        load_episodes(tmp_path / "nothing-here")


def test_atomic_write_leaves_old_file_and_no_temp_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "f.bin"
    atomic_write_bytes(target, b"old")

    def broken_replace(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.bin"]
