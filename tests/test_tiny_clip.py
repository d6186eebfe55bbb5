"""tiny-sim: open_clip registration, checkpoint format and config check, training pieces, and the
bundled checkpoint's caption accuracy on held-out kit renders (fixed seeds)."""
from __future__ import annotations

import argparse

import numpy as np
import pytest
import torch

from gem_lite.relevancy import pretrain, tiny_clip
from gem_lite.relevancy.backends import TINY_SIM_CHECKPOINT, load_backend
from gem_lite.relevancy.pretrain_data import (COLOR_NAMES, EMPTY_CLASS, N_CLASSES, OBJECT_KINDS, class_id,
                                              class_name, sample_batch, vocabulary)
from gem_lite.relevancy.pretrain_scenes import render_pool
from gem_lite.relevancy.tiny_clip import CheckpointMismatchError

# Held-out accuracy bounds for the bundled checkpoint on the first TEST_SCENES of its held-out scenes
# (316 object crops). Measured on exactly these crops: all 96.2 %, seen 96.1 %, unseen 96.4 %,
# top-down 97.5 %, views 95.8 %, colour 96.8 %; on the card's 40 scenes: 94.7 % overall. The bounds
# are the 90 % goal and a few points of slack for the subsets (float differences across CPUs).
TEST_SCENES = 12
MIN_ACCURACY = {"all": 0.90, "seen_colours": 0.88, "unseen_colours": 0.88, "top_down": 0.88,
                "views": 0.88, "colour_only": 0.92}


def test_tokenizer_is_registered_with_context_16():
    tok = tiny_clip.tokenizer()
    assert tok.context_length == 16  # not open_clip's silent fallback to 77
    assert tok(["a red block"]).shape == (1, 16)


def test_create_is_deterministic_and_standard_open_clip():
    import open_clip

    a, b = tiny_clip.create(seed=3), tiny_clip.create(seed=3)
    assert isinstance(a, open_clip.CLIP)
    assert sum(p.numel() for p in a.parameters()) == 7_774_593  # 17 x 128 positional rows at 32 px, patch 8
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(va, vb), k


def _trained_like(seed: int = 1) -> torch.nn.Module:
    """A random model whose used token rows differ from their seeded init, as after training."""
    model = tiny_clip.create(seed=seed, table_seed=5)
    ids = tiny_clip.tokenizer()(vocabulary()).unique()
    with torch.no_grad():
        model.token_embedding.weight[ids] += 0.1
    return model


def test_checkpoint_roundtrip_is_small_and_exact_up_to_fp16(tmp_path):
    model = _trained_like()
    path = tiny_clip.save(tmp_path / "m.pt", model, vocabulary=vocabulary(), table_seed=5, meta={"x": 1})
    assert path.stat().st_size < 4e6  # pruned token table: ~3 MB instead of 15.6 MB
    loaded, vocab, meta = tiny_clip.load(path)
    assert vocab == frozenset(vocabulary()) and meta == {"x": 1}
    tok = tiny_clip.tokenizer()(["a red block", "the white bowls"])
    with torch.no_grad():
        torch.testing.assert_close(loaded.encode_text(tok), model.encode_text(tok), atol=2e-2, rtol=1e-2)
        # the untouched rows (unknown words) come back exactly from the table seed
        torch.testing.assert_close(loaded.token_embedding.weight[1000], model.token_embedding.weight[1000])


def test_checkpoint_config_mismatch_names_both(tmp_path):
    path = tiny_clip.save(tmp_path / "m.pt", _trained_like(), vocabulary=vocabulary(), table_seed=5, meta={})
    ckpt = torch.load(path, weights_only=True)
    ckpt["model_cfg"]["vision_cfg"]["width"] = 256
    torch.save(ckpt, tmp_path / "wide.pt")
    with pytest.raises(CheckpointMismatchError) as err:
        tiny_clip.load(tmp_path / "wide.pt")
    msg = str(err.value)
    assert "wide.pt" in msg and "tiny-sim.json" in msg and "vision_cfg.width: 256 vs 128" in msg

    ckpt = torch.load(path, weights_only=True)  # same config, wrong tensor shape
    ckpt["state_dict"]["visual.proj"] = torch.zeros(64, 128, dtype=torch.float16)
    torch.save(ckpt, tmp_path / "shape.pt")
    with pytest.raises(CheckpointMismatchError, match="visual.proj"):
        tiny_clip.load(tmp_path / "shape.pt")

    torch.save({"state_dict": {}}, tmp_path / "other.pt")
    with pytest.raises(CheckpointMismatchError, match="not a gem_lite.tiny_clip/1 checkpoint"):
        load_backend("tiny-sim", "cpu", checkpoint=str(tmp_path / "other.pt"))
    with pytest.raises(FileNotFoundError, match="clip-pretrain"):
        tiny_clip.load(tmp_path / "missing.pt")


def test_classes_and_vocabulary_are_data_driven():
    assert N_CLASSES == len(COLOR_NAMES) * len(OBJECT_KINDS) == 22
    assert all(class_name(class_id(c, k.name)) == (c, k.name) for c in COLOR_NAMES for k in OBJECT_KINDS)
    assert class_name(EMPTY_CLASS) == ("", "table")
    vocab = set(vocabulary())
    assert set(COLOR_NAMES) <= vocab and {k.name for k in OBJECT_KINDS} | {k.plural for k in OBJECT_KINDS} <= vocab
    assert len(tiny_clip.tokenizer()(vocabulary())[0]) == 16  # every word fits the context


def test_clip_loss_prefers_aligned_pairs_and_handles_duplicates():
    g = torch.Generator().manual_seed(0)
    emb = torch.nn.functional.normalize(torch.randn(6, 8, generator=g), dim=-1)
    classes = torch.tensor([0, 1, 2, 3, 4, 5])
    aligned = pretrain.clip_loss(emb, emb, classes, torch.tensor(20.0))
    shuffled = pretrain.clip_loss(emb, emb[[1, 2, 3, 4, 5, 0]], classes, torch.tensor(20.0))
    assert aligned < shuffled
    dup = torch.tensor([0, 0, 1, 1, 2, 2])  # two identical captions per class: both are positives
    t = emb[[0, 0, 2, 2, 4, 4]]
    assert pretrain.clip_loss(t, t, dup, torch.tensor(50.0)) == pytest.approx(np.log(2), abs=1e-3)


def test_sample_batch_is_seeded_and_shaped():
    pool = render_pool(2, seed=7, progress=False)
    assert set(np.unique(pool.source)) == {0, 1, 2, 3}  # top-down and the three views
    a = sample_batch(pool, np.random.default_rng(0), 16, 64, (0.5,) * 3, (0.25,) * 3)
    b = sample_batch(pool, np.random.default_rng(0), 16, 64, (0.5,) * 3, (0.25,) * 3)
    assert a[0].shape == (16, 3, 64, 64) and torch.equal(a[0], b[0]) and a[1] == b[1]
    assert all(c.split()[-1] in vocabulary() for c in a[1])


def test_pretrain_smoke_writes_checkpoint_and_card(tmp_path):
    parser = argparse.ArgumentParser()
    pretrain.add_cli(parser.add_subparsers())
    out = tmp_path / "tiny.pt"
    args = parser.parse_args(["clip-pretrain", "--steps", "2", "--n-scenes", "2", "--threads", "1",
                              "--out", str(out)])
    cfg = pretrain.PretrainConfig(seed=args.seed or 0, steps=args.steps, n_scenes=args.n_scenes,
                                  n_eval_scenes=1, batch_size=16, threads=1)
    meta = pretrain.pretrain(cfg, out=out, device="cpu", progress=False)
    assert meta["steps_done"] == 2 and np.isfinite(meta["final_loss"])
    card = (tmp_path / "tiny_MODEL_CARD.md").read_text()
    assert "What it cannot do" in card and "Unknown words" in card and "2 of 2 steps" in card
    assert load_backend("tiny-sim", "cpu", checkpoint=str(out)).known_words == frozenset(vocabulary())
    assert callable(args.func)


def test_bundled_checkpoint_caption_accuracy_on_held_out_renders():
    assert TINY_SIM_CHECKPOINT.is_file(), "assets/tiny_sim_clip.pt is missing: run gem-lite clip-pretrain"
    backend = load_backend("tiny-sim", "cpu")
    meta = backend.meta
    held_out = render_pool(TEST_SCENES, meta["config"]["seed"], progress=False,
                           first_scene=pretrain.EVAL_SCENE_OFFSET)
    result = pretrain.evaluate(backend, held_out, seed=meta["config"]["seed"])
    assert result["n"] >= 300
    for key, bound in MIN_ACCURACY.items():
        assert result[key] >= bound, (key, result[key], bound)
