"""tiny-sim: open_clip registration, checkpoint format and config check, training pieces, and the
bundled checkpoint's caption accuracy on held-out kit renders (fixed seeds)."""
from __future__ import annotations


import numpy as np
import pytest
import torch

from gem_lite.cli import build_parser
from gem_lite.clip import tiny_clip
from gem_lite.clip.pretrain import train as pretrain
from gem_lite.clip.backends import TINY_SIM_CHECKPOINT, load_backend
from gem_lite.clip.pretrain.data import (CLASS_KIND, CLASSES, COLOR_NAMES, EMPTY_CLASS, N_CLASSES,
                                         OBJECT_KINDS, class_id, class_name, eval_prompts, kind_index,
                                         random_scene, sample_batch, vocabulary)
from gem_lite.clip.pretrain.scenes import render_pool
from gem_lite.clip.tiny_clip import CheckpointMismatchError

# Held-out accuracy bounds for the bundled checkpoint on the first TEST_SCENES of its held-out scenes
# (323 object crops, 313-way zero-shot, chance 0.3 %). Measured on exactly these crops: all 26.0 %,
# top-down 23.5 %, views 26.9 %, colour 97.2 %, colour/shade given the kind 97.8 %, blocks and bowls
# over the 22 block/bowl prompts 85.7 %; on the card's 40 scenes 28.9 % / 96.4 % / 98.2 % / 90.0 %.
# The object kind is the weak part (18 shapes and 20 holes at 32 px); the colour, which tells a
# task's distractors apart, is not. Bounds: a few points of slack (float differences across CPUs).
TEST_SCENES = 12
MIN_ACCURACY = {"all": 0.20, "top_down": 0.18, "views": 0.20, "colour_only": 0.92, "label_in_kind": 0.92,
                "block_bowl": 0.80}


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
    assert N_CLASSES == sum(len(k.labels) for k in OBJECT_KINDS) == len(CLASSES)
    assert all(class_name(class_id(*class_name(k))) == class_name(k) for k in range(N_CLASSES))
    assert class_name(EMPTY_CLASS) == ("", "table")
    prompts = eval_prompts()
    assert len(set(prompts)) == N_CLASSES  # every class has its own zero-shot prompt
    assert "the lightest brown block" in prompts and "the red mug handle" in prompts and "the star hole" in prompts
    vocab = set(vocabulary())
    kind_words = {w for k in OBJECT_KINDS for w in tiny_clip.words(k.name)}
    # "stand tile" and "hanoi side" are internal names: captions call them "... brown block" / "... side"
    assert set(COLOR_NAMES) <= vocab and kind_words - {"hanoi", "tile"} <= vocab
    tok = tiny_clip.tokenizer()
    assert all((tok([p])[0] > 0).sum() < 16 for p in prompts)  # no prompt is cut by the 16-token context


def test_every_kind_is_rendered_with_its_labels():
    """The scene sampler reaches every whole kind and label, and the mug handle part comes with its mugs."""
    seen = {(OBJECT_KINDS[o.kind].name, o.colour) for i in range(400) for o in random_scene(np.random.default_rng([0, i]))}
    whole = {(k.name, c) for k in OBJECT_KINDS if k.builder is not None for c in k.labels}
    assert len(seen & whole) / len(whole) > 0.95 and {k for k, _ in seen} == {k.name for k in OBJECT_KINDS
                                                                              if k.builder is not None}
    pool = render_pool(3, seed=11, progress=False)
    kinds = {OBJECT_KINDS[CLASS_KIND[k]].name for k in pool.classes if k != EMPTY_CLASS}
    if "mug" in kinds:
        assert "mug handle" in kinds


def test_handle_part_mask_is_the_side_beyond_the_radius():
    from gem_lite.clip.pretrain.scenes import Label, label_masks

    seg = np.full((4, 6), -1)
    seg[1:3, 0:6] = 7
    xy = np.stack(np.meshgrid(np.arange(6) * 0.01, np.zeros(4)), -1)  # column c is at x = c cm
    (whole, k0), (part, k1) = label_masks(seg, xy, [Label((7,), 0, (0.0, 0.0, 0.0)),
                                                    Label((7,), 1, (0.0, 0.0, 0.0), part_min_x=0.025)])
    assert (k0, k1) == (0, 1) and whole.sum() == 12 and part.sum() == 6 and part[1:3, 3:].all()
    (turned, _), = label_masks(seg, xy, [Label((7,), 1, (0.05, 0.0, np.pi), part_min_x=0.025)])
    assert turned[:, :3].sum() == 6 and not turned[:, 3:].any()  # yaw pi: the handle points to -x


def test_every_task_instruction_word_is_in_the_vocabulary(env):
    """Every word of every registered task variant's instructions (2 test seeds each) is a training
    caption word and a known word of the bundled checkpoint, so the relevancy code never warns."""
    from gem_lite.sim import task_names
    from gem_lite.sim.seeds import split_seeds

    vocab = set(vocabulary())
    known = set.intersection(*(set(load_backend(b, "cpu").known_words) for b in ("tiny-sim", "tiny-sim-v2", "tiny-sim-v3")))
    unknown = {}
    for name in task_names():
        for seed in split_seeds("test", 2):
            env.reset(name, seed, "test")
            for goal in env.task.goals:
                missing = set(tiny_clip.words(goal.instruction)) - (vocab & known)
                if missing:
                    unknown[goal.instruction] = sorted(missing)
    assert not unknown, unknown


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


def _soft_clip_loss(logits: torch.Tensor, positive: torch.Tensor) -> torch.Tensor:
    """Reference: mean of the two cross-entropies against row-normalised positives (image i x text j)."""
    def ce(lg, pos):
        return -(pos / pos.sum(1, keepdim=True) * torch.log_softmax(lg, 1)).sum(1).mean()
    return (ce(logits, positive) + ce(logits.T, positive.T)) / 2


def test_kind_only_captions_are_positives_for_every_class_of_the_kind():
    """Caption 0 "the pentagon" (kind only) of a red pentagon is also right for image 1, a blue
    pentagon, but caption 1 "a blue pentagon" is not right for image 0, and neither is anything for
    image 2, a block."""
    classes = torch.tensor([class_id("red", "pentagon"), class_id("blue", "pentagon"), class_id("red", "block")])
    assert CLASS_KIND[classes[0]] == CLASS_KIND[classes[1]] == kind_index("pentagon") != CLASS_KIND[classes[2]]
    g = torch.Generator().manual_seed(1)
    img, txt = (torch.nn.functional.normalize(torch.randn(3, 8, generator=g), dim=-1) for _ in range(2))
    scale = torch.tensor(20.0)
    logits = scale * img @ txt.T
    shared = pretrain.clip_loss(img, txt, classes, scale, torch.tensor([True, False, False]))
    expected = torch.tensor([[1.0, 0, 0], [1, 1, 0], [0, 0, 1]])
    assert shared == pytest.approx(float(_soft_clip_loss(logits, expected)), abs=1e-5)
    strict = pretrain.clip_loss(img, txt, classes, scale, torch.zeros(3, dtype=torch.bool))
    assert strict == pytest.approx(float(_soft_clip_loss(logits, torch.eye(3))), abs=1e-5)
    assert strict == pytest.approx(float(pretrain.clip_loss(img, txt, classes, scale)), abs=1e-7)


def test_sample_batch_is_seeded_and_shaped():
    pool = render_pool(2, seed=7, progress=False)
    assert set(np.unique(pool.source)) == {0, 1, 2, 3}  # top-down and the three views
    a = sample_batch(pool, np.random.default_rng(0), 16, 64, (0.5,) * 3, (0.25,) * 3)
    b = sample_batch(pool, np.random.default_rng(0), 16, 64, (0.5,) * 3, (0.25,) * 3)
    assert a[0].shape == (16, 3, 64, 64) and torch.equal(a[0], b[0]) and a[1] == b[1]
    assert all(set(tiny_clip.words(c)) <= set(vocabulary()) for c in a[1])
    assert a[3].shape == (16,) and a[3].dtype == torch.bool
    # a kind-only caption names no colour or shade (else it would be a positive for the wrong class)
    assert all(not set(tiny_clip.words(c)) & (set(COLOR_NAMES) | {"lightest", "darkest", "lighter", "darker"})
               for only, c in zip(a[3].tolist(), a[1]) if only)


def test_pretrain_smoke_writes_checkpoint_and_card(tmp_path):
    out = tmp_path / "tiny.pt"
    args = build_parser().parse_args(["clip-pretrain", "--steps", "2", "--n-scenes", "2", "--threads", "1",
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
