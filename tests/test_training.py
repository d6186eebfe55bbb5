"""Training: a small GEM overfits two demonstrations; resume equals an uninterrupted run."""
import numpy as np
import pytest
import torch

from gem_lite.clip.backends import load_backend
from gem_lite.errors import InputError
from gem_lite.models import PickConfig, PlaceConfig
from gem_lite.perception.geometry import yaw_to_bin
from gem_lite.relevancy.extractor import RelevancyExtractor
from gem_lite.sim.dataset import episode_dir, load_episodes
from gem_lite.sim.rollout import collect
from gem_lite.training.data import examples_from_episodes, make_batch
from gem_lite.training.policies import GemPolicy
from gem_lite.training.trainer import CheckpointMismatchError, TrainConfig, Trainer

TASK = "put-block-in-bowl-seen-colors"


@pytest.fixture(scope="module")
def examples(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    collect(TASK, "train", 2, root, progress=False)
    episodes = load_episodes(episode_dir(root, TASK, "train"))
    return examples_from_episodes(episodes, RelevancyExtractor(load_backend("tiny-sim")), progress=False)


def small_policy(seed=0, n=8):
    torch.manual_seed(seed)
    pick = PickConfig(n_rotations=n, unet_widths=(8, 8, 16), kernel_hidden=64)
    place = PlaceConfig(n_rotations=n, unet_widths=(8, 8, 16))
    return GemPolicy(pick, place, backend="tiny-sim")


def test_yaw_bins_wrap():
    assert yaw_to_bin(torch.tensor([0.0, np.pi / 2, -np.pi / 4, 2 * np.pi - 1e-6]), 8).tolist() == [0, 2, 7, 0]


def test_tiny_gem_overfits_two_demonstrations_to_near_zero_loss(examples):
    """The first step of two demos, full batch, no augmentation: a tiny GEM (n = 4) memorises both
    maps (~10^5-way each). Measured: 14.5 at the start, exactly 0.0 from step ~120 (with the
    gradient clipping; without it, spikes to 30 kept undoing the fit)."""
    firsts = [ex for ex in examples if ex.source[2] == 0]
    assert len(firsts) == 2
    torch.manual_seed(0)
    policy = GemPolicy(PickConfig(n_rotations=4, unet_widths=(8, 8, 16), kernel_hidden=64),
                       PlaceConfig(n_rotations=4, unet_widths=(8, 8, 16)), backend="tiny-sim")
    trainer = Trainer(policy, firsts, TrainConfig(steps=160, batch_size=2, lr=3e-3, augment=False, val_every=0,
                                                  checkpoint_every=0))
    history = trainer.train(progress=False)
    assert history[0]["loss"] > 10
    _, parts = policy.loss(make_batch(firsts))
    assert parts["pick"] < 0.05 and parts["place"] < 0.05, parts


def test_resume_gives_the_same_result_as_an_uninterrupted_run(examples, tmp_path):
    config = TrainConfig(steps=6, batch_size=2, lr=1e-3, val_every=0, checkpoint_every=3)
    straight = Trainer(small_policy(), examples, config)
    straight.train(progress=False)

    ckpt = tmp_path / "gem.ckpt"
    first = Trainer(small_policy(), examples, config, checkpoint=ckpt)
    real_step = first._train_step

    def ctrl_c_at_step_3():  # a real interruption: Ctrl-C mid-run, the checkpoint written on the way out
        if first.step == 3:
            raise KeyboardInterrupt
        return real_step()

    first._train_step = ctrl_c_at_step_3
    with pytest.raises(KeyboardInterrupt):
        first.train(progress=False)
    resumed = Trainer(small_policy(seed=1), examples, config, checkpoint=ckpt)  # other init: all from the file
    assert resumed.resume() and resumed.step == 3
    resumed.train(progress=False)
    for a, b in zip(straight.policy.state_dict().values(), resumed.policy.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6)
    assert [h["loss"] for h in straight.history] == pytest.approx([h["loss"] for h in resumed.history], rel=1e-5)


def test_checkpoint_of_another_model_is_refused(examples, tmp_path):
    ckpt = tmp_path / "gem.ckpt"
    Trainer(small_policy(n=8), examples, TrainConfig(steps=1, batch_size=1), checkpoint=ckpt).train(progress=False)
    other = Trainer(small_policy(n=12), examples, TrainConfig(steps=1), checkpoint=ckpt)
    with pytest.raises(CheckpointMismatchError, match="n_rotations"):
        other.resume()


def test_training_without_examples_is_an_error_unless_the_run_is_finished(examples, tmp_path):
    with pytest.raises(InputError, match="no training examples.*gem-lite collect"):
        Trainer(small_policy(), [], TrainConfig(steps=1)).train(progress=False)
    ckpt = tmp_path / "gem.ckpt"
    done = Trainer(small_policy(), examples, TrainConfig(steps=1, batch_size=1), checkpoint=ckpt)
    done.train(progress=False)
    again = Trainer(small_policy(), [], TrainConfig(steps=1, batch_size=1), checkpoint=ckpt)
    assert again.resume() and again.train(progress=False) == done.history  # nothing left to train


def test_nan_loss_stops_with_the_step_and_the_fix(examples):
    policy = small_policy()
    with torch.no_grad():
        next(policy.parameters()).fill_(float("nan"))
    with pytest.raises(FloatingPointError, match="step 1.*learning rate"):
        Trainer(policy, examples, TrainConfig(steps=2, batch_size=1)).train(progress=False)


def test_unknown_config_key_is_an_error():
    with pytest.raises(ValueError, match="unknown TrainConfig key"):
        TrainConfig.from_dict({"step": 10})


def test_cosine_schedule_falls_from_lr_to_zero(examples):
    trainer = Trainer(small_policy(), examples, TrainConfig(steps=10, lr=2e-3))
    rates = []
    for step in range(11):
        trainer.step = step
        rates.append(trainer.learning_rate())
    assert rates[0] == pytest.approx(2e-3) and rates[5] == pytest.approx(1e-3) and rates[10] == pytest.approx(0.0)
    assert all(a > b for a, b in zip(rates, rates[1:]))
    trainer = Trainer(small_policy(), examples, TrainConfig(steps=10, lr=2e-3, cosine=False))
    trainer.step = 7
    assert trainer.learning_rate() == pytest.approx(2e-3)


def test_val_selection_keeps_the_best_of_a_known_sequence(examples, tmp_path):
    """A scorer that returns 10, 30, 20, 30 at steps 2, 4, 6, 8: the run must end on the weights
    of step 4 (the first 30; a tie does not replace it) and record the whole curve."""
    scores, seen = iter([10.0, 30.0, 20.0, 30.0]), []

    def scorer(policy):
        seen.append({k: v.clone() for k, v in policy.state_dict().items()})
        return next(scores)

    config = TrainConfig(steps=8, batch_size=2, lr=1e-3, val_every=0, checkpoint_every=0, select_every=2)
    trainer = Trainer(small_policy(), examples, config, checkpoint=tmp_path / "sel.ckpt", scorer=scorer)
    trainer.train(progress=False)
    curve = trainer.selection["curve"]
    assert all(point.pop("wall_s") >= 0 for point in curve)  # each check's cost is recorded
    assert trainer.selection == {"curve": [{"step": s, "score": v} for s, v in zip((2, 4, 6, 8), (10, 30, 20, 30))],
                                 "best_step": 4, "best_score": 30.0}
    final = trainer.policy.state_dict()
    assert all(torch.equal(final[k], seen[1][k]) for k in final)
    assert not all(torch.equal(final[k], seen[3][k]) for k in final)  # the last weights differ: a real choice
    saved = torch.load(tmp_path / "sel.ckpt", weights_only=True)
    assert all(torch.equal(saved["model"][k], seen[1][k]) for k in final) and saved["selection"]["best_step"] == 4


def test_selection_without_a_scorer_is_an_error(examples):
    with pytest.raises(ValueError, match="needs a scorer"):
        Trainer(small_policy(), examples, TrainConfig(select_every=2))
