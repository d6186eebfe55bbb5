"""Bad input and interruptions: every case gives a message that says what was wrong and what to do,
exits non-zero where it failed, and loses nothing; nothing gets stuck and nothing answers wrongly
in silence. One test per case, table-driven, through ``gem_lite.cli.main`` where it is a CLI case.

The module collects 3 oracle demonstrations and trains a GEM for 2 steps through the CLI once
(about 40 CPU-seconds); the cases reuse copies of that folder.
"""
from __future__ import annotations

import datetime
import errno
import json
import os
import pickle
import shutil
import stat
import time
import warnings
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import torch

from gem_lite import io as kit_io
from gem_lite.cli import main
from gem_lite.errors import DataError, GemLiteError, InputError, StateError
from gem_lite.clip.backends import load_backend
from gem_lite.relevancy.extractor import RelevancyConfig, RelevancyExtractor
from gem_lite.relevancy.textual import warn_unknown_words
from gem_lite.sim import dataset
from gem_lite.sim.dataset import episode_dir, list_episodes, load_episode, load_episodes
from gem_lite.sim.env import Environment
from gem_lite.sim.rollout import collect
from gem_lite.training.agent import load_agent
from gem_lite.training.data import examples_from_episodes
from gem_lite.training.trainer import CheckpointMismatchError, TrainConfig, Trainer

TASK = "put-block-in-bowl-seen-colors"
FAST_TRAIN = ["--steps", "2", "--batch-size", "2", "--val-demos", "0"]


def cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``gem-lite argv``; argparse's own exits count as statuses."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:
        code = e.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A dataset of 3 train demos and a checkpoint trained on them for 2 steps, both via the CLI."""
    root = tmp_path_factory.mktemp("bad_input")
    data = root / "data"
    assert main(["collect", "--task", TASK, "--n", "3", "--data", str(data)]) == 0
    assert main(["train", "--task", TASK, "--demos", "2", "--data", str(data), "--out", str(root / "gem.ckpt"),
                 *FAST_TRAIN]) == 0
    return root


@pytest.fixture
def data(base, tmp_path) -> Path:
    """A private copy of the module's dataset."""
    shutil.copytree(base / "data", tmp_path / "data")
    return tmp_path / "data"


# ----- 1: a corrupt episode no longer leaves the user stuck ---------------------------------------
def test_1_collect_replaces_a_corrupt_episode_and_train_then_runs(data, tmp_path, capsys):
    folder = episode_dir(data, TASK, "train")
    seeds = [int(path.stem) for path in list_episodes(folder)]
    victim = folder / f"{seeds[1]:06d}.npz"
    victim.write_bytes(victim.read_bytes()[: victim.stat().st_size // 2])
    train = ["train", "--task", TASK, "--demos", "3", "--data", data, "--out", tmp_path / "gem.ckpt", *FAST_TRAIN]

    with pytest.warns(UserWarning, match="corrupt"):
        code, _, err = cli(train, capsys)
    assert code == 2 and "gem-lite collect" in err and "holds only 2" in err

    with pytest.warns(UserWarning, match=f"{victim.stem}.json.*collected again"):
        code, out, _ = cli(["collect", "--task", TASK, "--n", "3", "--data", data], capsys)
    assert code == 0 and out.startswith("3 demonstrations")
    assert [int(path.stem) for path in list_episodes(folder)] == seeds  # the same seed, collected again
    assert load_episode(folder / f"{victim.stem}.json").seed == seeds[1]
    assert (folder / f"{victim.name}.corrupt").exists()  # set aside, not deleted

    code, out, err = cli(train, capsys)
    assert code == 0 and "trained gem" in out, err


# ----- 2: relevancy scores the phrase it was given, and says what it cannot know ------------------
@pytest.mark.parametrize("instruction, scored", [
    (None, {"pick": True, "place": True}),                                  # the scene's own instruction
    ("put the zorp blocks in a blarg bowl", {"pick": False, "place": False}),  # nothing to score against
])
def test_2_relevancy_scores_only_phrases_with_known_targets(instruction, scored, tmp_path, capsys):
    report = tmp_path / "rel.json"
    argv = ["relevancy", "--task", TASK, "--seed", "10001", "--json", report]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the made-up words warn (pinned below)
        code, out, _ = cli(argv + (["--instruction", instruction] if instruction else []), capsys)
    assert code == 0
    result = json.loads(report.read_text())
    for role, known in scored.items():
        verdicts = {result[role][k]["on_target"] for k in ("textual", "fused") if result[role][k]}
        if known:
            assert verdicts <= {True, False} and result[role]["target_bodies"]
        else:
            assert verdicts == {None} and result[role]["target_bodies"] is None
            assert f"not scored: {result[role]['phrase']!r}" in out


@pytest.mark.parametrize("phrase, message", [
    ("zorp block", r"does not know the word\(s\) \['zorp'\]"),
    ("red \N{LARGE RED SQUARE} block", "does not know the word.*\N{LARGE RED SQUARE}"),
    ("red block " * 8, "takes 18 tokens but backend 'tiny-sim' reads only 16"),
])
def test_2_unknown_words_symbols_and_long_phrases_warn(phrase, message):
    with pytest.warns(UserWarning, match=message):
        warn_unknown_words(load_backend("tiny-sim"), phrase)


def test_2_a_known_short_phrase_does_not_warn():  # control for the three above
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_unknown_words(load_backend("tiny-sim"), "red block") == []


# ----- 3: resume after Ctrl-C is exact ------------------------------------------------------------
@pytest.fixture(scope="module")
def examples(base):
    episodes = load_episodes(episode_dir(base / "data", TASK, "train"), 2)
    return examples_from_episodes(episodes, RelevancyExtractor(load_backend("tiny-sim")), progress=False)


def tiny_policy(seed: int = 0):
    from gem_lite.models import PickConfig, PlaceConfig
    from gem_lite.training.policies import GemPolicy

    torch.manual_seed(seed)
    return GemPolicy(PickConfig(n_rotations=4, unet_widths=(4, 4, 8), kernel_hidden=16),
                     PlaceConfig(n_rotations=4, unet_widths=(4, 4, 8)), backend="tiny-sim")


CONFIG = TrainConfig(steps=8, batch_size=2, lr=1e-3, val_every=0, checkpoint_every=3)


def interrupt_in_loss(trainer, at_call):
    """Ctrl-C inside the forward pass of step ``at_call``: after the sampler drew its batch."""
    real, calls = trainer.policy.loss, [0]

    def loss(batch):
        calls[0] += 1
        if calls[0] == at_call:
            raise KeyboardInterrupt
        return real(batch)
    trainer.policy.loss = loss


def interrupt_in_update(trainer, at_call):
    """Ctrl-C inside ``optimizer.step()`` of step ``at_call``, after the weights changed."""
    calls = [0]

    def hook(optimizer, args, kwargs):
        calls[0] += 1
        if calls[0] == at_call:
            raise KeyboardInterrupt
    trainer.optimizer.register_step_post_hook(hook)


@pytest.mark.parametrize("interrupt, at, resumes_at", [
    (interrupt_in_loss, 5, 4),    # step 5 had drawn its batch: saved as of step 4, sampler rewound
    (interrupt_in_update, 5, 3),  # step 5 had changed the weights: nothing saved, step 3's checkpoint kept
])
def test_3_resume_after_ctrl_c_equals_an_uninterrupted_run(examples, tmp_path, interrupt, at, resumes_at):
    straight = Trainer(tiny_policy(), examples, CONFIG)
    straight.train(progress=False)

    ckpt = tmp_path / "gem.ckpt"
    first = Trainer(tiny_policy(), examples, CONFIG, checkpoint=ckpt)
    interrupt(first, at)
    with pytest.raises(KeyboardInterrupt):
        first.train(progress=False)
    resumed = Trainer(tiny_policy(seed=1), examples, CONFIG, checkpoint=ckpt)  # other init: all from the file
    assert resumed.resume() and resumed.step == resumes_at
    earlier = dict(resumed.earlier_elapsed)
    assert earlier["cpu_s"] > 0 and earlier["wall_s"] > 0  # the first part's time came with the checkpoint
    resumed.train(progress=False)
    assert [h["loss"] for h in resumed.history] == [h["loss"] for h in straight.history]  # bit for bit
    assert resumed.elapsed["cpu_s"] > earlier["cpu_s"] and resumed.earlier_elapsed == earlier  # both parts summed
    assert torch.load(ckpt, weights_only=True)["elapsed"] == resumed.elapsed
    for (name, a), b in zip(straight.policy.state_dict().items(), resumed.policy.state_dict().values()):
        assert torch.equal(a, b), name


# ----- 4: resume refuses new settings, accepts a respelled path -----------------------------------
@pytest.mark.parametrize("change, code, message", [
    (["--lr", "0.5"], 2, "'lr': (0.004, 0.5)"),  # the default rate, 4e-3, against the new one
    (["--batch-size", "4"], 2, "'batch_size': (2, 4)"),
    (["--seed", "7"], 2, "'seed': (0, 7)"),
    (["--steps", "1"], 2, "is at step 2, beyond steps = 1"),  # more steps go on; fewer would claim a shorter run
    (["--data", "./{data}"], 0, "for 2 steps"),   # the same folder spelled otherwise: resumed (done)
])
def test_4_resume_refuses_other_settings_but_not_a_respelled_path(base, change, code, message, capsys,
                                                                 monkeypatch, tmp_path):
    monkeypatch.chdir(base)
    ckpt = tmp_path / "gem.ckpt"
    shutil.copy(base / "gem.ckpt", ckpt)
    argv = ["train", "--task", TASK, "--demos", "2", "--data", "data", "--out", ckpt, *FAST_TRAIN]
    change = [c.format(data="data") for c in change]
    i = argv.index(change[0]) if change[0] in argv else None
    argv = argv[:i] + change + argv[i + 2:] if i is not None else argv + change
    before = ckpt.read_bytes()
    result, out, err = cli(argv, capsys)
    assert result == code and message in (err if code else out)
    if code:
        assert "--out" in err and ckpt.read_bytes() == before  # the finished run is left as it was


# ----- 5: a sidecar of another task or split is refused, naming the file --------------------------
@pytest.mark.parametrize("command", ["train", "replay"])
def test_5_a_foreign_sidecar_is_refused(data, tmp_path, command, capsys):
    folder = episode_dir(data, TASK, "train")
    sidecar = list_episodes(folder)[0]
    meta = json.loads(sidecar.read_text())
    sidecar.write_text(json.dumps({**meta, "task": "towers-of-hanoi-seq-seen-colors"}))
    argv = {"train": ["train", "--task", TASK, "--demos", "2", "--data", data, "--out", tmp_path / "g.ckpt",
                      *FAST_TRAIN],
            "replay": ["replay", "--task", TASK, "--data", data, "--episode", "0", "--html", tmp_path / "r.html"]}
    code, _, err = cli(argv[command], capsys)
    assert code == 2
    assert str(sidecar) in err and "towers-of-hanoi-seq-seen-colors" in err and "move it to" in err
    assert not (tmp_path / "r.html").exists() and not (tmp_path / "g.ckpt").exists()


# ----- 6: messages, not tracebacks -----------------------------------------------------------------
def _json_file(d):
    (d / "x.json").write_text('{"a": 1}')
    return d / "x.json"


def _pickle_file(d):
    (d / "x.pkl").write_bytes(pickle.dumps({"model": datetime.date(2020, 1, 1)}))  # a global torch refuses
    return d / "x.pkl"


def _empty_file(d):
    (d / "empty.ckpt").write_bytes(b"")
    return d / "empty.ckpt"


def _a_file(d):
    (d / "plain").write_text("not a folder")
    return d / "plain"


@pytest.mark.parametrize("make, argv, message", [
    (None, ["collect", "--task", TASK, "--n", "0", "--data", "{d}/data"], "argument --n: must be between 1"),
    (None, ["evaluate", "--ckpt", "{d}/x", "--task", TASK, "--episodes", "0", "--html", "{d}/e.html"],
     "argument --episodes: must be between 1"),
    (_empty_file, ["evaluate", "--ckpt", "{f}", "--task", TASK, "--episodes", "1"], "the file is empty"),
    (_json_file, ["evaluate", "--ckpt", "{f}", "--task", TASK, "--episodes", "1"], "is not a readable checkpoint"),
    (_pickle_file, ["evaluate", "--ckpt", "{f}", "--task", TASK, "--episodes", "1"], "is not a readable checkpoint"),
    (None, ["evaluate", "--ckpt", "{d}", "--task", TASK, "--episodes", "1"], "is a folder, not a checkpoint"),
    (None, ["train", "--task", TASK, "--demos", "1", "--data", "{d}", "--out", "{d}", *FAST_TRAIN],
     "is a folder; give a checkpoint file path"),
    (_a_file, ["train", "--task", TASK, "--demos", "1", "--data", "{f}", "--out", "{d}/g.ckpt", *FAST_TRAIN],
     "is a file, not a dataset folder"),
    (_a_file, ["collect", "--task", TASK, "--n", "1", "--data", "{f}"], "choose another --data folder"),
])
def test_6_bad_files_and_counts_give_messages(make, argv, message, tmp_path, capsys):
    f = make(tmp_path) if make else None
    code, _, err = cli([a.format(d=tmp_path, f=f) for a in argv], capsys)
    assert code == 2 and message in err, err
    assert "Traceback" not in err and "weights_only" not in err  # torch's advice to unpickle is not passed on


def test_6_a_full_disk_is_a_message_and_leaves_no_partial_file(tmp_path, capsys, monkeypatch):
    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(os, "fsync", full)
    out = tmp_path / "o.json"
    code, _, err = cli(["oracle", "--task", TASK, "--split", "test", "--episodes", "1", "--json", out], capsys)
    assert code == 2 and f"cannot write {out}: No space left on device" in err and "free disk space" in err
    assert list(tmp_path.iterdir()) == []


def test_6_a_bug_keeps_its_traceback(monkeypatch):
    """Only kit errors become messages: anything else is a bug and must not be hidden."""
    import gem_lite.cli as cli_module

    monkeypatch.setattr(cli_module, "cmd_tasks", lambda args: [][1])  # a planted bug
    with pytest.raises(IndexError):
        main(["tasks"])


def test_6_every_kit_error_class_derives_from_the_base():
    import inspect

    import gem_lite
    from gem_lite.clip import backends, tiny_clip
    from gem_lite.sim import env, oracle
    from gem_lite.training import trainer
    from gem_lite.viz import viewer

    classes = [backends.BackendUnavailableError, tiny_clip.CheckpointMismatchError, env.SceneError,
               oracle.OracleFailure, trainer.CheckpointMismatchError, trainer.LossNotFiniteError,
               viewer.ViewerError, dataset.CorruptEpisodeError]
    assert all(issubclass(c, GemLiteError) for c in classes)
    root = Path(gem_lite.__file__).parent  # no module raises a bare built-in any more
    offenders = [f"{path.relative_to(root)}:{i}" for path in root.rglob("*.py")
                 for i, line in enumerate(path.read_text().splitlines(), 1)
                 if any(f"raise {name}(" in line for name in ("ValueError", "RuntimeError", "FileNotFoundError"))]
    assert not offenders, offenders
    assert inspect.getmro(InputError)[1:3] == (GemLiteError, ValueError)  # user code catching ValueError still works


# ----- 7: numbers are range-checked, naming the flag -----------------------------------------------
@pytest.mark.parametrize("argv, message", [
    (["evaluate", "--ckpt", "x", "--task", TASK, "--episodes", "-3"], "argument --episodes: must be between 1"),
    (["oracle", "--task", TASK, "--episodes", "1000000000"], "argument --episodes: must be between 1 and 10000"),
    (["oracle", "--task", TASK, "--split", "test", "--first-seed", "0", "--episodes", "1"],
     "--first-seed) 0 is not a test seed"),
    (["oracle", "--task", TASK, "--split", "val", "--first-seed", "10001", "--episodes", "1"],
     "--first-seed) 10001 is not a val seed"),
    (["oracle", "--task", TASK, "--first-seed", "-5"], "argument --first-seed: must be between 0"),
    (["train", "--task", TASK, "--demos", "1", "--data", "d", "--out", "o", "--batch-size", "0"],
     "argument --batch-size: must be between 1"),
    (["train", "--task", TASK, "--demos", "1", "--data", "d", "--out", "o", "--steps", "0"],
     "argument --steps: must be between 1"),
    (["train", "--task", TASK, "--demos", "1", "--data", "d", "--out", "o", "--lr", "nan"],
     "argument --lr: must be a finite number above 0"),
])
def test_7_numbers_out_of_range_are_refused_before_any_work(argv, message, capsys):
    t0 = time.perf_counter()
    code, _, err = cli(argv, capsys)
    assert code == 2 and message in err, err
    assert time.perf_counter() - t0 < 5  # refused up front, not after relevancy maps or episodes


@pytest.mark.parametrize("make", [
    lambda: TrainConfig(batch_size=0), lambda: TrainConfig(steps=0), lambda: TrainConfig(lr=float("inf")),
])
def test_7_the_library_checks_the_same_ranges(make):
    with pytest.raises(InputError, match="must be"):
        make()


def test_7_evaluate_refuses_zero_episodes():
    from gem_lite.sim.rollout import evaluate

    with pytest.raises(InputError, match="at least 1"):
        evaluate(None, TASK, "test", 0)


# ----- 8: the playground's state stays consistent after bad input ----------------------------------
@pytest.fixture(scope="module")
def playground(base):
    from gem_lite.viz.playground import Playground

    pg = Playground(load_agent(base / "gem.ckpt"), TASK, 10001, "test")
    yield pg
    pg.close()


def test_8_playground_bad_input_leaves_a_usable_scene(playground):
    pg = playground
    assert pg.set_task_seed(TASK, 10001, "test"), pg.error
    body = pg.info["pick_bodies"][0]
    pose = p.getBasePositionAndOrientation(body, physicsClientId=pg.env.client)

    assert not pg.set_task_seed("put-block-in-bowl-unseen-colors", -1) and "seed must be" in pg.error
    assert pg.task == TASK and pg.env.task.full_name == TASK and pg.env.seed == 10001  # nothing changed

    assert not pg.rotate_object(float("nan")) and "finite" in pg.error
    assert p.getBasePositionAndOrientation(body, physicsClientId=pg.env.client) == pose

    assert pg.set_phrases("zorp block", "blue bowl") and any("zorp" in n for n in pg.notes)
    assert not pg.set_instruction("make me a sandwich") and "cannot parse" in pg.error
    assert pg.notes == []  # the failed call's (no) warnings, not the previous call's

    assert pg.run_action(), pg.error  # the episode is still playable


# ----- 9: an unavailable backend fails at once, before any collection ------------------------------
@pytest.mark.parametrize("env, cause", [
    ({"HF_HUB_OFFLINE": "1"}, "HF_HUB_OFFLINE=1"),
    ({"HF_HUB_OFFLINE": "", "HF_ENDPOINT": "http://127.0.0.1:9"}, "the hub 127.0.0.1:9 cannot be reached"),
])
def test_9_an_unavailable_backend_fails_fast_and_names_the_flag(env, cause, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "empty-cache"))
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    data = tmp_path / "data"
    t0 = time.perf_counter()
    code, _, err = cli(["train", "--task", TASK, "--demos", "1", "--data", data, "--out", tmp_path / "g.ckpt",
                        "--backend", "ViT-B-32/openai"], capsys)
    assert code == 2 and cause in err and "--backend tiny-sim" in err
    assert time.perf_counter() - t0 < 5
    assert not data.exists()  # no validation demos were collected first


# ----- 10: small ones ------------------------------------------------------------------------------
def test_10_stale_temporary_files_are_removed(tmp_path):
    target = tmp_path / "attempts.json"
    stale = tmp_path / ".attempts.json.abc123.tmp"
    other = tmp_path / ".other.json.abc123.tmp"  # another file's: not ours to remove
    stale.write_text("half")
    other.write_text("half")
    kit_io.atomic_write_json(target, {"last_seed": 4})
    assert not stale.exists() and other.exists() and json.loads(target.read_text()) == {"last_seed": 4}


def test_10_the_folder_is_flushed_after_the_rename(tmp_path, monkeypatch):
    flushed, real = [], os.fsync

    def fsync(fd):
        flushed.append(stat.S_ISDIR(os.fstat(fd).st_mode))
        real(fd)
    monkeypatch.setattr(os, "fsync", fsync)
    kit_io.atomic_write_bytes(tmp_path / "f.bin", b"x")
    assert flushed == [False, True]  # the file, then its folder


def test_10_writes_never_touch_the_process_umask(tmp_path, monkeypatch):
    def umask(mask):
        raise AssertionError("os.umask called while writing: racy in a threaded kernel")
    monkeypatch.setattr(os, "umask", umask)
    path = kit_io.atomic_write_bytes(tmp_path / "f.bin", b"x")
    assert stat.S_IMODE(path.stat().st_mode) == kit_io.FILE_MODE
    assert kit_io.FILE_MODE & 0o600 == 0o600  # the owner can always read and write


@pytest.mark.parametrize("call", ["step", "render"])
def test_10_a_closed_environment_gives_the_kits_error(call):
    env = Environment()
    env.reset(TASK, 0)
    action = None
    env.close()
    with pytest.raises(StateError, match="closed; create a new one"):
        env.step(action) if call == "step" else env.render()


@pytest.mark.parametrize("damage, message", [
    ("format", "has dataset format 1 (written by gem_lite"),
    ("attempts", "attempts.json cannot be read (JSONDecodeError"),
])
def test_10_format_and_attempts_errors_name_the_file_and_cause(data, damage, message):
    folder = episode_dir(data, TASK, "train")
    sidecar = list_episodes(folder)[0]
    if damage == "format":
        load_episode(sidecar)  # control: the episode as collected loads
        sidecar.write_text(json.dumps({**json.loads(sidecar.read_text()), "format": 1}))  # before the oracle change
        with pytest.raises(DataError) as info:
            load_episode(sidecar)
        assert message in str(info.value) and str(sidecar) in str(info.value)
        assert "place labels of round objects changed" in str(info.value) and f"delete {folder}" in str(info.value)
        with pytest.raises(DataError, match="has dataset format 1"):  # collect refuses it too, not resumes over it
            collect(TASK, "train", 4, data, progress=False)
    else:
        (folder / "attempts.json").write_text("{broken")
        with pytest.raises(DataError) as info:
            collect(TASK, "train", 4, data, progress=False)
        assert message in str(info.value) and str(folder / "attempts.json") in str(info.value) and "delete it" in str(info.value)


# ----- 11: the lock installs beyond Linux x86_64 ---------------------------------------------------
def test_11_the_lock_pins_exactly_and_marks_the_linux_only_packages():
    lock = Path(__file__).resolve().parent.parent / "environment.lock"
    lines = [line for line in lock.read_text().splitlines() if line.strip() and not line.startswith("#")]
    assert all("==" in line for line in lines)  # exact pins only
    markers = {line.split("==")[0]: line.partition(";")[2].strip() for line in lines if ";" in line}
    linux_only = {line.split("==")[0] for line in lines if line.startswith(("nvidia-", "cuda-", "triton=="))}
    assert len(linux_only) == 19
    assert {name for name, marker in markers.items()
            if marker == 'sys_platform == "linux" and platform_machine == "x86_64"'} == linux_only
    assert {name: marker for name, marker in markers.items() if name not in linux_only} == {
        "appnope": 'sys_platform == "darwin"', "colorama": 'sys_platform == "win32"',
        "pywinpty": 'sys_platform == "win32"'}  # what macOS and Windows add, pinned as tools/check_lock.py resolved it


# ----- 12: the write order of the dataset ----------------------------------------------------------
def test_12_a_failed_npz_write_leaves_no_episode_and_the_seed_is_collected_again(tmp_path, monkeypatch):
    real, calls = dataset.atomic_save_npz, [0]

    def fail_second(path, **arrays):
        calls[0] += 1
        if calls[0] == 2:
            raise kit_io.WriteError(f"cannot write {path}: No space left on device")
        return real(path, **arrays)
    monkeypatch.setattr(dataset, "atomic_save_npz", fail_second)
    with pytest.raises(kit_io.WriteError):
        collect(TASK, "train", 2, tmp_path, store_views=False, progress=False)
    folder = episode_dir(tmp_path, TASK, "train")
    assert len(list_episodes(folder)) == 1  # no JSON without its npz: the episode does not exist
    monkeypatch.setattr(dataset, "atomic_save_npz", real)
    paths = collect(TASK, "train", 2, tmp_path, store_views=False, progress=False)
    uninterrupted = collect(TASK, "train", 2, tmp_path / "straight", store_views=False, progress=False)
    assert [path.stem for path in paths] == [path.stem for path in uninterrupted]
