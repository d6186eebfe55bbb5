"""The agent and the training run: labels round-trip to the oracle's poses, every model acts,
checkpoints are self-contained and refuse the wrong model, bad input gets a clear error, and a
short training beats an untrained model on held-out seeds."""
import numpy as np
import pytest
import torch

from gem_lite.cli import main
from gem_lite.clip.backends import load_backend
from gem_lite.models import Ablation, maps_to_action
from gem_lite.perception.geometry import yaw_to_bin
from gem_lite.relevancy.extractor import RelevancyExtractor
from gem_lite.sim import Environment
from gem_lite.sim.dataset import episode_dir, load_episodes
from gem_lite.sim.rollout import collect, evaluate
from gem_lite.training.agent import Agent, load_agent
from gem_lite.training.data import examples_from_episodes, make_batch, relevancy_config
from gem_lite.training.policies import POLICIES, make_policy
from gem_lite.training.run import TrainSpec, evaluate_checkpoint, train
from gem_lite.training.trainer import CheckpointMismatchError, TrainConfig

TASK = "put-block-in-bowl-seen-colors"


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("agent")
    collect(TASK, "train", 4, root, progress=False)
    collect(TASK, "val", 4, root, progress=False)  # train() finds them and collects nothing
    return root


@pytest.fixture(scope="module")
def episodes(data):
    return load_episodes(episode_dir(data, TASK, "train"))


@pytest.fixture(scope="module")
def extractor():
    return RelevancyExtractor(load_backend("tiny-sim"))


def one_hot_map(n, uv, i, shape=(320, 160)):
    m = torch.zeros(n, *shape)
    m[i, uv[0], uv[1]] = 1.0
    return m


def test_labels_round_trip_to_the_oracles_action(episodes, extractor):
    """label (pixel, bin) -> one-hot maps -> maps_to_action gives the oracle's poses back: xy within
    half a cell diagonal, the pick yaw within half a bin, and the object's turn (place yaw - pick
    yaw) within half a bin (the place yaw itself adds both bins' rounding)."""
    examples = examples_from_episodes(episodes, extractor, progress=False)
    n, cell = 16, 0.003125
    for ex, action in zip(examples, [a for ep in episodes for a in ep.actions]):
        b = make_batch([ex])
        pick_bin, place_bin = yaw_to_bin(b["pick_yaw"], n).item(), yaw_to_bin(b["place_delta"], n).item()
        obs_height = ex.sample.rgbd[3].numpy()
        decoded = maps_to_action(one_hot_map(n, b["pick_uv"][0], pick_bin), one_hot_map(n, b["place_uv"][0], place_bin),
                                 obs_height)
        for got, want in ((decoded.pick, action.pick), (decoded.place, action.place)):
            assert np.hypot(*(np.array(got.position[:2]) - want.position[:2])) <= cell / np.sqrt(2) + 1e-9
        turn = lambda a: a.place.yaw - a.pick.yaw
        for err in (decoded.pick.yaw - action.pick.yaw, turn(decoded) - turn(action)):
            err = (err + np.pi) % (2 * np.pi) - np.pi
            assert abs(err) <= np.pi / n + 1e-6, (decoded, action)
        assert abs(decoded.pick.position[2] - action.pick.position[2]) < 0.01  # height from the heightmap


@pytest.mark.parametrize("kind", POLICIES)
def test_every_model_turns_an_observation_into_an_action(kind, episodes, extractor):
    torch.manual_seed(0)
    policy = make_policy(kind, extractor.backend.embed_dim, extractor.backend.name)
    agent = Agent(policy, extractor, (TASK,))
    obs, instruction = episodes[0].observation(0), episodes[0].meta["instructions"][0]
    decision = agent.decide(obs, instruction, TASK)
    assert decision.place_map.shape == (16, 320, 160)
    assert decision.pick_map.shape[1:] == (320, 160)
    assert (decision.relevancy is not None) == (kind == "gem")  # baselines skip the relevancy maps
    x, y, _ = decision.action.pick.position
    (x0, x1), (y0, y1) = obs.top_down.grid.bounds[:2]
    assert x0 <= x <= x1 and y0 <= y <= y1
    # the place map is conditioned on the pick argmax: another pick gives another place map
    other = policy.place_logits(decision.inputs, torch.tensor([[10, 10]]))
    assert not torch.allclose(other, policy.place_logits(decision.inputs, torch.tensor([[300, 150]])))


def test_ablations_switch_the_relevancy_inputs_and_are_gem_only():
    assert relevancy_config(Ablation(no_multiview_relevancy=True)).multi_view is False
    assert relevancy_config(Ablation(no_visual_relevancy=True)).use_visual is False
    assert relevancy_config(Ablation()).multi_view and relevancy_config(Ablation()).use_visual
    with pytest.raises(ValueError, match="switches of GEM"):
        make_policy("cliport", 128, "tiny-sim", Ablation(no_relevancy=True))
    with pytest.raises(ValueError, match="unknown model"):
        make_policy("cliport-lite", 128, "tiny-sim")


def small_config(steps, **kw):
    return TrainConfig(steps=steps, batch_size=4, lr=3e-3, val_every=max(steps // 2, 1), checkpoint_every=0, **kw)


def test_checkpoint_is_self_contained_and_resumes(data, tmp_path):
    ckpt = tmp_path / "gem.ckpt"
    spec = TrainSpec((TASK,), n_demos=2, n_val=2)
    first = train(spec, data, ckpt, small_config(2), progress=False)
    assert any("val_loss" in h for h in first.history)
    again = train(spec, data, ckpt, small_config(3), progress=False)  # resumes at 2, runs one more
    assert again.step == 3 and len(again.history) == 3 and again.history[:2] == first.history

    agent = load_agent(ckpt)
    demos = sorted(load_episodes(episode_dir(data, TASK, "train")), key=lambda e: e.seed)[:2]
    assert len(agent.extractor.database) == 2 * sum(len(ep.actions) for ep in demos)  # a pick and a place event per step
    inputs = agent.decide(demos[0].observation(0), demos[0].meta["instructions"][0], TASK).inputs
    assert torch.allclose(agent.policy.pick_logits(inputs), again.policy.eval().pick_logits(inputs), atol=1e-5)

    with pytest.raises(CheckpointMismatchError, match="n_demos"):
        train(TrainSpec((TASK,), n_demos=3, n_val=2), data, ckpt, small_config(4), progress=False)
    with pytest.raises(CheckpointMismatchError, match="kind"):
        train(TrainSpec((TASK,), n_demos=2, n_val=2, model="transporter-lan"), data, ckpt, small_config(4),
              progress=False)


def test_a_finished_run_rerun_computes_no_relevancy_and_is_still_checked(data, tmp_path, monkeypatch):
    ckpt = tmp_path / "gem.ckpt"
    spec = TrainSpec((TASK,), n_demos=2, n_val=2)
    first = train(spec, data, ckpt, small_config(2), progress=False)

    def no_maps(*args, **kwargs):
        raise AssertionError("relevancy maps computed")

    monkeypatch.setattr("gem_lite.training.run.examples_from_episodes", no_maps)
    again = train(spec, data, ckpt, small_config(2), progress=False)  # a cell resumed for its evaluation
    assert again.step == 2 and again.history == first.history
    with pytest.raises(AssertionError, match="maps computed"):  # control: training on needs the examples
        train(spec, data, ckpt, small_config(3), progress=False)
    with pytest.raises(CheckpointMismatchError, match="kind"):  # a finished checkpoint of another model
        train(TrainSpec((TASK,), n_demos=2, n_val=2, model="transporter-lan"), data, ckpt, small_config(2),
              progress=False)


def test_bad_training_input_gets_a_clear_error(data, tmp_path, capsys):
    args = ["train", "--task", TASK, "--data", str(data), "--out", str(tmp_path / "x.ckpt"), "--steps", "1"]
    assert main(args + ["--demos", "9"]) == 2
    assert "asked for 9 demonstrations" in capsys.readouterr().err
    empty = tmp_path / "empty"
    (empty / f"{TASK}-train").mkdir(parents=True)
    assert main(["train", "--task", TASK, "--data", str(empty), "--out", str(tmp_path / "y.ckpt"), "--demos", "1"]) == 2
    assert "holds no demonstrations" in capsys.readouterr().err
    assert main(["evaluate", "--ckpt", str(tmp_path / "missing.ckpt"), "--task", TASK]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown ablation"):
        TrainSpec(ablation="no-brain")
    assert main(args + ["--demos", "1", "--place-crop", "20"]) == 2
    assert "place_crop must be an odd number of feature cells >= 3" in capsys.readouterr().err


@pytest.mark.parametrize("kind", POLICIES)
def test_the_place_crop_sets_every_models_place_kernel(kind, episodes, extractor):
    """One setting, every model's kernel: the place map of a 15-cell crop differs from the default's
    on the same weights' pick (mutation control: the same crop gives the same map)."""
    maps = []
    for crop in (15, 15, TrainSpec.place_crop):
        torch.manual_seed(0)
        policy = make_policy(kind, extractor.backend.embed_dim, extractor.backend.name, place_crop=crop)
        assert policy.describe()["place"]["crop_size"] == crop
        inputs = Agent(policy, extractor, (TASK,)).decide(episodes[0].observation(0),
                                                          episodes[0].meta["instructions"][0], TASK).inputs
        maps.append(policy.place_logits(inputs, torch.tensor([[160, 80]])))
    assert torch.equal(maps[0], maps[1]) and maps[0].shape == maps[2].shape
    assert not torch.allclose(maps[0], maps[2])


def test_short_training_beats_an_untrained_model_on_held_out_seeds(data, tmp_path):
    """4 demos, 150 steps of a full-size GEM: it must pick and place better than its own untrained
    initialisation on 6 val seeds it never saw (demos and validation use other seeds)."""
    ckpt = tmp_path / "gem.ckpt"
    config = small_config(150)
    trainer = train(TrainSpec((TASK,), n_demos=4, n_val=2), data, ckpt, config, progress=False)
    trained = load_agent(ckpt)
    torch.manual_seed(config.seed)
    untrained = Agent(make_policy("gem", 128, "tiny-sim"), trained.extractor, (TASK,))
    seeds = dict(first_seed=1001)  # val-split seeds beyond the 2 used for validation
    score = evaluate(trained, TASK, "val", 6, progress=False, **seeds).score
    baseline = evaluate(untrained, TASK, "val", 6, progress=False, **seeds).score
    assert trainer.history[-1]["loss"] < trainer.history[0]["loss"]
    assert score >= 50 and score > baseline + 25, (score, baseline)


def test_multi_task_training_pools_the_tasks_examples(data, tmp_path):
    """GEM-multi: one model on several tasks; the checkpoint lists them and the agent accepts each."""
    other = "put-block-in-bowl-unseen-colors"
    collect(other, "train", 1, data, progress=False)
    trainer = train(TrainSpec((TASK, other), n_demos=1, n_val=1), data, tmp_path / "multi.ckpt", small_config(1),
                    progress=False)
    assert {ex.source[0] for ex in trainer.examples} == {TASK, other}
    assert {ex.source[0] for ex in trainer.val_examples} == {TASK, other}
    agent = load_agent(tmp_path / "multi.ckpt")
    assert agent.tasks == (TASK, other)
    agent.check_task(other)
    with pytest.raises(ValueError, match="trained on .*, not on 'packing-shapes'; train one for it"):
        evaluate_checkpoint(tmp_path / "multi.ckpt", "packing-shapes", "test", 1)


@pytest.mark.parametrize("task", ["separating-piles-seen-colors", "stack-block-pyramid-seq-seen-colors"])
def test_gem_trains_and_acts_on_a_push_task_and_a_sequential_task(task, tmp_path):
    """The training path is task-agnostic: a push task (the action is a push start and end) and a
    six-step task train from their oracle demos and give an executable action."""
    collect(task, "train", 1, tmp_path, progress=False)
    trainer = train(TrainSpec((task,), n_demos=1, n_val=0), tmp_path, tmp_path / "gem.ckpt",
                    small_config(4), progress=False)
    assert len(trainer.examples) == len(load_episodes(episode_dir(tmp_path, task, "train"))[0].actions)
    agent = load_agent(tmp_path / "gem.ckpt")
    env = Environment()
    obs, info = env.reset(task, 10001, "test")
    action = agent(obs, info)
    _, _, _, info = env.step(action)
    assert info["failure"] is None or not info["failure"].startswith("unreachable"), info["failure"]
    env.close()


def test_val_selection_in_the_simulator_and_evaluate_on_val(data, tmp_path, capsys):
    """select_every runs the agent on val seeds in the simulator, and the CLI scores a checkpoint
    on the val split."""
    ckpt = tmp_path / "sel.ckpt"
    trainer = train(TrainSpec((TASK,), n_demos=2, n_val=1), data, ckpt, small_config(2, select_every=1, select_episodes=1),
                    progress=False)
    assert [c["step"] for c in trainer.selection["curve"]] == [1, 2]
    assert trainer.selection["best_step"] in (1, 2)
    saved = torch.load(ckpt, weights_only=True)
    assert saved["selection"] == trainer.selection
    assert main(["evaluate", "--ckpt", str(ckpt), "--task", TASK, "--split", "val", "--episodes", "1"]) == 0
    assert "val: score" in capsys.readouterr().out
