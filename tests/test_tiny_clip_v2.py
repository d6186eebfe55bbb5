"""tiny-sim v2 and v3: their own registered architectures beside v1, the v2 recipe's data pipeline
(balanced kinds, lookalike neighbours, several captions per crop, any-angle turns, lighting; v3 keeps
it with a ResNet image tower), deterministic tiny-budget training and exact resume."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from gem_lite.cli import build_parser
from gem_lite.clip import tiny_clip
from gem_lite.clip.backends import BACKENDS, TINY_SIM_CHECKPOINT, load_backend
from gem_lite.clip.pretrain import data
from gem_lite.clip.pretrain import train as pretrain
from gem_lite.clip.pretrain.data import (CLASS_KIND, EMPTY_CLASS, BatchConfig, CropConfig, lookalike_kinds,
                                         rotate_crops, sample_batch, vocabulary)
from gem_lite.clip.pretrain.scenes import render_pool
from gem_lite.clip.tiny_clip import CheckpointMismatchError
from gem_lite.errors import DataError, InputError
from gem_lite.sim.assets import HANOI_TILE_HEIGHT

MEAN, STD = (0.5,) * 3, (0.25,) * 3
TINY = replace(pretrain.V2, steps=4, warmup=2, batch_size=12, n_scenes=2, n_eval_scenes=1, checkpoint_every=2)
"""The v2 recipe on a tiny budget (2 scenes, 4 steps of 12 crops x 2 captions)."""
NEW = pytest.mark.parametrize("name", ["tiny-sim-v2", "tiny-sim-v3"])
"""The architectures after v1 (v3: open_clip's ModifiedResNet image tower, with BatchNorm buffers)."""


@pytest.fixture(scope="module")
def pool():
    return render_pool(2, seed=7, scene_cfg=TINY.scenes, progress=False)


def _weights(model) -> dict:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def _assert_same(a: dict, b: dict) -> None:
    for k in a:
        assert torch.equal(a[k], b[k]), k


@NEW
def test_each_is_a_registered_open_clip_model_beside_v1(tmp_path, name):
    import open_clip

    assert set(tiny_clip.model_names()) >= {"tiny-sim", "tiny-sim-v2", "tiny-sim-v3"}
    backend = load_backend(name, "cpu", pretrained=False)
    assert isinstance(backend.model, open_clip.CLIP) and backend.image_size == 48
    assert tiny_clip.model_config(name)["vision_cfg"]["image_size"] == 48
    assert tiny_clip.model_config("tiny-sim")["vision_cfg"]["image_size"] == 32  # v1 untouched
    assert backend.tokenizer.context_length == 16
    assert backend.encode_images(np.zeros((2, 40, 40, 3), np.uint8)).shape == (2, 128)
    path = tiny_clip.save(tmp_path / "new.pt", backend.model, vocabulary=vocabulary(), table_seed=0, meta={},
                          name=name)
    ckpt = torch.load(path, weights_only=True)
    assert ckpt["model_name"] == name and ckpt["model_cfg"] == tiny_clip.model_config(name)
    loaded = load_backend(name, "cpu", checkpoint=str(path))
    assert loaded.image_size == 48 and loaded.known_words == frozenset(vocabulary())
    crops = np.random.default_rng(0).integers(0, 256, (3, 48, 48, 3), dtype=np.uint8)
    # fp16 storage: the reloaded model embeds crops as the saved one did (BatchNorm statistics included)
    assert torch.allclose(loaded.encode_images(crops), backend.encode_images(crops), atol=5e-3)


def test_v3_has_a_resnet_image_tower():
    from open_clip.modified_resnet import ModifiedResNet

    assert isinstance(tiny_clip.create(0, 0, "tiny-sim-v3").visual, ModifiedResNet)


def test_each_version_refuses_the_other_and_unknown_names(tmp_path):
    v2 = tiny_clip.save(tmp_path / "v2.pt", tiny_clip.create(name="tiny-sim-v2"), vocabulary=vocabulary(),
                        table_seed=0, meta={}, name="tiny-sim-v2")
    with pytest.raises(CheckpointMismatchError, match=r"holds a 'tiny-sim-v2' model, not 'tiny-sim'.*--backend tiny-sim-v2"):
        load_backend("tiny-sim", "cpu", checkpoint=str(v2))
    assert TINY_SIM_CHECKPOINT.is_file()
    with pytest.raises(CheckpointMismatchError, match=r"holds a 'tiny-sim' model, not 'tiny-sim-v2'"):
        load_backend("tiny-sim-v2", "cpu", checkpoint=str(TINY_SIM_CHECKPOINT))
    ckpt = torch.load(v2, weights_only=True)
    ckpt["model_name"] = "tiny-sim-v9"
    torch.save(ckpt, tmp_path / "v9.pt")
    with pytest.raises(CheckpointMismatchError, match=r"'tiny-sim-v9'.*known: tiny-sim, tiny-sim-v2, tiny-sim-v3"):
        tiny_clip.load(tmp_path / "v9.pt", name="tiny-sim-v2")
    assert load_backend("tiny-sim", "cpu").image_size == 32  # the bundled v1 still loads as v1


def test_shipped_v2_checkpoint_loads_through_the_registry_and_matches_its_recipe():
    backend = load_backend("tiny-sim-v2", "cpu")
    assert backend.image_size == 48 and backend.meta["model_name"] == "tiny-sim-v2"
    trained = pretrain.PretrainConfig.from_dict(backend.meta["config"])
    assert replace(trained, max_minutes=None) == pretrain.V2  # the preset is what was trained
    assert backend.meta["steps_done"] == pretrain.V2.steps and not backend.meta["stopped_early"]
    assert backend.meta["metrics"]["mixed"]["all"] > 0.3  # its own held-out scenes (measured 39.0 %)


def test_shipped_v3_checkpoint_is_the_default_and_matches_its_recipe():
    from gem_lite.clip.backends import DEFAULT_BACKEND

    backend = load_backend(DEFAULT_BACKEND, "cpu")
    assert DEFAULT_BACKEND == "tiny-sim-v3" and backend.meta["model_name"] == "tiny-sim-v3"
    trained = pretrain.PretrainConfig.from_dict(backend.meta["config"])
    assert trained == pretrain.V3 and backend.meta["steps_done"] == pretrain.V3.steps
    assert not backend.meta["stopped_early"]
    assert backend.meta["metrics"]["extractor"]["all"] > 0.7  # its own held-out scenes (measured 73.7 %)
    assert BACKENDS["tiny-sim-v3"].checkpoint.stat().st_size <= 16e6  # the size limit


def test_shipped_v4_checkpoint_matches_its_recipe():
    backend = load_backend("tiny-sim-v4", "cpu")
    trained = pretrain.PretrainConfig.from_dict(backend.meta["config"])
    assert trained == pretrain.V4 and trained.scenes.rope_heap > 0 and trained.scenes.on_rod > 0
    assert backend.meta["steps_done"] == pretrain.V4.steps and not backend.meta["stopped_early"]
    assert BACKENDS["tiny-sim-v4"].checkpoint.stat().st_size <= 16e6


def test_batches_are_a_function_of_the_seed(pool):
    def draw(seed):
        return sample_batch(pool, np.random.default_rng(seed), 24, 48, MEAN, STD, TINY.crops, TINY.batch)

    a, b, c = draw(0), draw(0), draw(1)
    assert torch.equal(a[0], b[0]) and a[1] == b[1] and torch.equal(a[2], b[2]) and torch.equal(a[3], b[3])
    assert not torch.equal(a[0], c[0])  # another seed, other crops
    images, captions, classes, kind_only = a
    assert images.shape == (24, 3, 48, 48) and len(captions) == 48 and kind_only.shape == (48,)
    assert all(set(tiny_clip.words(t)) <= set(vocabulary()) for t in captions)


def test_lookalike_batches_put_lookalike_kinds_side_by_side(pool):
    """With p_lookalike = 1 every object sample after the first is a lookalike of the one before
    it (where the pool has one); with 0, far fewer are."""
    def share(p):
        _, _, classes, _ = sample_batch(pool, np.random.default_rng(3), 200, 16, MEAN, STD, CropConfig(),
                                        BatchConfig(p_lookalike=p))
        kinds = [int(CLASS_KIND[k]) for k in classes.tolist() if k != EMPTY_CLASS]
        present = set(kinds) | {int(CLASS_KIND[k]) for k in pool.classes if k != EMPTY_CLASS}
        pairs = [(a, b) for a, b in zip(kinds, kinds[1:]) if set(lookalike_kinds(a)) & present]
        return np.mean([b in lookalike_kinds(a) for a, b in pairs])

    assert share(1.0) == 1.0
    assert share(0.0) < 0.5


def test_two_captions_per_crop_are_both_positives():
    classes = torch.tensor([data.class_id("red", "block"), data.class_id("blue", "pentagon")])
    text_classes = classes.repeat_interleave(2)
    kind_only = torch.tensor([False, False, False, True])  # caption 3 "the pentagon"
    g = torch.Generator().manual_seed(0)
    img = torch.nn.functional.normalize(torch.randn(2, 8, generator=g), dim=-1)
    txt = torch.nn.functional.normalize(torch.randn(4, 8, generator=g), dim=-1)
    scale = torch.tensor(10.0)
    logits = scale * img @ txt.T  # (2, 4)
    positive = torch.tensor([[1.0, 1, 0, 0], [0, 0, 1, 1]])

    def ce(lg, pos):
        return -(pos / pos.sum(1, keepdim=True) * torch.log_softmax(lg, 1)).sum(1).mean()

    expected = (ce(logits, positive) + ce(logits.T, positive.T)) / 2
    got = pretrain.clip_loss(img, txt, classes, scale, kind_only, text_classes)
    assert float(got) == pytest.approx(float(expected), abs=1e-6)
    wrong = pretrain.clip_loss(img, txt, classes, scale, kind_only, text_classes.flip(0))
    assert float(wrong) != pytest.approx(float(expected), abs=1e-3)  # the pairing matters


def test_rotate_crops_turns_the_central_part():
    rng = np.random.default_rng(0)
    window = rng.integers(0, 256, (60, 60, 3), dtype=np.uint8)
    window[:30] = 255  # top half white: a turn by pi puts it at the bottom
    centre = window[10:50, 10:50]
    straight = rotate_crops([window], np.array([0.0]), 40, (0.0,) * 3, (1.0,) * 3)[0]
    turned = rotate_crops([window], np.array([np.pi]), 40, (0.0,) * 3, (1.0,) * 3)[0]
    ref = torch.from_numpy(centre.astype(np.float32) / 255).permute(2, 0, 1)
    assert (straight - ref).abs().mean() < 0.08
    assert (turned - ref.flip(1).flip(2)).abs().mean() < 0.08
    assert (turned - ref).abs().mean() > 0.2


@NEW
def test_tiny_budget_pretrain_is_deterministic_from_its_seed(tmp_path, name):
    """The clip-pretrain entry point twice with one seed writes the same weights; another seed not."""
    cfg = replace(TINY, model=name)
    metas, states = [], []
    for run in ("a", "b"):
        metas.append(pretrain.pretrain(cfg, out=tmp_path / run / "new.pt", progress=False))
        states.append(torch.load(tmp_path / run / "new.pt", weights_only=True))
        assert not pretrain.state_path(tmp_path / run / "new.pt").exists()  # a finished run leaves no resume file
    _assert_same(states[0]["state_dict"], states[1]["state_dict"])
    assert torch.equal(states[0]["token_rows"], states[1]["token_rows"])
    assert metas[0]["steps_done"] == 4 and metas[0]["model_name"] == name == states[0]["model_name"]
    pretrain.pretrain(replace(cfg, seed=2), out=tmp_path / "c" / "new.pt", progress=False)
    other = torch.load(tmp_path / "c" / "new.pt", weights_only=True)["state_dict"]
    assert any(not torch.equal(other[k], v) for k, v in states[0]["state_dict"].items())
    card = (tmp_path / "a" / "new_MODEL_CARD.md").read_text()
    assert f"# Model card: {name}" in card and f"--model {name}" in card and "any-angle turns" in card


@NEW
def test_interrupted_run_resumes_to_the_same_weights(pool, tmp_path, monkeypatch, name):
    cfg = replace(TINY, model=name)
    full = tiny_clip.create(0, 0, name)
    pretrain.train(full, pool, cfg, progress=False)

    calls = {"n": 0}
    real = pretrain.sample_batch

    def interrupt_at_step_4(*args, **kwargs):  # step index 3: three steps done, one periodic save at 2
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    state = pretrain.state_path(tmp_path / "new.pt")
    monkeypatch.setattr(pretrain, "sample_batch", interrupt_at_step_4)
    model = tiny_clip.create(0, 0, name)
    with pytest.raises(KeyboardInterrupt):
        pretrain.train(model, pool, cfg, progress=False, resume=state)
    saved = torch.load(state, weights_only=True)
    assert saved["step"] == 3 and saved["train_seconds"] > 0  # the interrupted part's time is kept
    monkeypatch.setattr(pretrain, "sample_batch", real)
    with pytest.raises(DataError, match="another config"):
        pretrain.train(tiny_clip.create(0, 0, name), pool, replace(cfg, lr=1e-3), progress=False,
                       resume=state)
    resumed = tiny_clip.create(0, 0, name)  # fresh weights: all state comes from the file
    log = pretrain.train(resumed, pool, cfg, progress=False, resume=state)
    assert log["resumed_from_step"] == 3 and log["steps_done"] == 4
    assert log["total_train_seconds"] == pytest.approx(saved["train_seconds"] + log["train_seconds"], abs=0.01)
    _assert_same(_weights(full), _weights(resumed))


def test_cli_picks_the_v2_recipe():
    args = build_parser().parse_args(["clip-pretrain", "--model", "tiny-sim-v2", "--steps", "7"])
    assert args.model == "tiny-sim-v2" and pretrain.PRESETS[args.model].crops.rotate
    with pytest.raises(SystemExit):
        build_parser().parse_args(["clip-pretrain", "--model", "tiny-sim-v9"])
    with pytest.raises(ValueError, match="PretrainConfig.model must be one of"):
        replace(pretrain.V2, model="tiny-sim-v9")


# ---- v4's two layouts ------------------------------------------------------------------------------
def test_a_rope_heap_is_a_compact_chain_resting_on_the_table():
    from gem_lite.clip.pretrain.objects import HEAP_RADIUS, rope_heap
    from gem_lite.sim.rope import BEAD_HALF, N_BEADS, SPACING

    beads = rope_heap((0.5, 0.1, 0.0), np.random.default_rng(3), N_BEADS)  # (20, 3) world m
    assert beads.shape == (N_BEADS, 3)
    gaps = np.linalg.norm(np.diff(beads[:, :2], axis=0), axis=1)
    assert np.all(gaps <= SPACING + 1e-9) and np.all(gaps >= 0.8 * SPACING - 1e-9)  # still a chain
    spread = np.hypot(beads[:, 0] - 0.5, beads[:, 1] - 0.1)
    assert spread.max() <= HEAP_RADIUS + SPACING  # a heap, not the 28 cm rope laid out
    assert np.all(beads[:, 2] >= BEAD_HALF - 1e-9) and np.any(beads[:, 2] > BEAD_HALF)  # some beads on others
    np.testing.assert_array_equal(beads, rope_heap((0.5, 0.1, 0.0), np.random.default_rng(3), N_BEADS))


def test_v4_scenes_hold_rope_heaps_and_rings_on_rods_and_earlier_recipes_none():
    ring, side = data.kind_index("ring"), data.kind_index("hanoi side")
    v3 = [o for i in range(300) for o in data.random_scene(np.random.default_rng([0, i]), pretrain.V3.scenes)]
    assert {o.variant for o in v3} == {""}
    scenes = [data.random_scene(np.random.default_rng([0, i]), pretrain.V4.scenes) for i in range(300)]
    variants = [o.variant for s in scenes for o in s]
    assert variants.count("heap") >= 10 and variants.count("on rod") >= 3
    for scene in scenes:
        for o in (o for o in scene if o.variant == "on rod"):
            assert o.kind == ring
            rods = [s.position[:2] for s in scene if s.kind == side]
            assert o.position[:2] in rods and o.position[2] >= HANOI_TILE_HEIGHT  # on a rod, on the tile


def test_tower_scenes_stack_smaller_disks_of_distinct_colours_on_a_sides_rod():
    from gem_lite.sim.assets import RING_THICKNESS

    ring, side = data.kind_index("ring"), data.kind_index("hanoi side")
    cfg = replace(pretrain.V3.scenes, tower=1.0)
    towers = 0
    for i in range(100):
        scene = data.random_scene(np.random.default_rng([0, i]), cfg)
        for s in (o for o in scene if o.kind == side):
            disks = [o for o in scene if o.variant.startswith("disk ") and o.position[:2] == s.position[:2]]
            assert 1 <= len(disks) <= 3 and all(o.kind == ring for o in disks)  # tower 1.0: every side has one
            assert [o.position[2] for o in disks] == [HANOI_TILE_HEIGHT + k * RING_THICKNESS for k in range(len(disks))]
            sizes = [int(o.variant.split()[1]) for o in disks]
            assert sizes == sorted(sizes, reverse=True) and len(set(sizes)) == len(sizes)  # smaller on larger
            assert len({o.colour for o in disks}) == len(disks)
            towers += 1
    assert towers >= 10
    assert not any(o.variant.startswith("disk ") for i in range(100)  # tower 0 (v3, v4): no towers
                   for o in data.random_scene(np.random.default_rng([0, i]), pretrain.V4.scenes))


def test_a_tower_renders_each_disk_as_a_rim_around_the_one_above():
    from gem_lite.clip.pretrain.scenes import SceneRenderer
    from gem_lite.sim.assets import RING_OUTER, RING_THICKNESS

    side, ring = data.kind_index("hanoi side"), data.kind_index("ring")
    scene = [data.SceneObject(side, "darker brown side", (0.5, 0.0, 0.0), 0.3, 1),
             data.SceneObject(ring, "red", (0.5, 0.0, HANOI_TILE_HEIGHT), 0.0, 2, "disk 2"),
             data.SceneObject(ring, "blue", (0.5, 0.0, HANOI_TILE_HEIGHT + RING_THICKNESS), 0.0, 3, "disk 0")]
    with SceneRenderer(robot=False) as r:
        obs, labels = r.render(scene)
    seg, grid = obs.top_down.segmentation, obs.top_down.grid
    rim = (RING_OUTER[0] + RING_OUTER[2]) / 2  # outside the small disk, on the large one
    assert seg[grid.xy_to_pix(0.5 + rim, 0.0)] in labels[1].bodies
    assert seg[grid.xy_to_pix(0.5 + 0.022, 0.0)] in labels[2].bodies  # the small disk covers the large one


def test_a_ring_on_a_rod_renders_on_the_stand(tmp_path):
    from gem_lite.clip.pretrain.scenes import SceneRenderer

    side, ring = data.kind_index("hanoi side"), data.kind_index("ring")
    scene = [data.SceneObject(side, "darker brown side", (0.5, 0.0, 0.0), 0.3, 1),
             data.SceneObject(ring, "red", (0.5, 0.0, HANOI_TILE_HEIGHT), 0.0, 2, "on rod")]
    with SceneRenderer(robot=False) as r:
        obs, labels = r.render(scene)
    seg = obs.top_down.segmentation
    u, v = obs.top_down.grid.xy_to_pix(0.5 + 0.022, 0.0)  # on the disk, 2.2 cm from the rod
    assert seg[u, v] in labels[1].bodies  # the disk covers the tile there, seen from above
    assert obs.top_down.heightmap[u, v] > HANOI_TILE_HEIGHT


def test_pretrain_refuses_an_unregistered_backend_before_rendering(monkeypatch):
    from gem_lite.clip import backends
    from gem_lite.clip.pretrain import scenes

    monkeypatch.setattr(backends, "BACKENDS", {k: v for k, v in BACKENDS.items() if k != "tiny-sim-v2"})
    monkeypatch.setattr(scenes, "render_pool", lambda *a, **k: pytest.fail("rendered before the check"))
    with pytest.raises(ValueError, match="no backend entry; add it to gem_lite.clip.backends.BACKENDS"):
        pretrain.pretrain(TINY, write=False, progress=False)


def test_kind_weights_change_how_often_a_kind_is_drawn_in_scenes_and_batches(pool):
    """An override of one kind's weight multiplies its share of scene objects and of batch samples;
    a misspelt kind is refused."""
    ring = data.kind_index("ring")

    def scene_share(overrides):
        cfg = data.SceneConfig(kind_weights=overrides)
        objects = [o for i in range(200) for o in data.random_scene(np.random.default_rng([0, i]), cfg)]
        return np.mean([o.kind == ring for o in objects])

    assert scene_share((("ring", 8.0),)) > 3 * scene_share(())
    present = sorted({int(CLASS_KIND[k]) for k in pool.classes if k != EMPTY_CLASS})
    assert len(present) >= 3
    kind = present[0]

    def batch_share(overrides):
        _, _, classes, _ = sample_batch(pool, np.random.default_rng(5), 300, 16, MEAN, STD, CropConfig(),
                                        BatchConfig(kind_weights=overrides))
        return np.mean([int(CLASS_KIND[k]) == kind for k in classes.tolist() if k != EMPTY_CLASS])

    assert batch_share(((data.OBJECT_KINDS[kind].name, 100.0),)) > 0.8 > batch_share(())
    with pytest.raises(InputError, match="unknown kinds"):
        data.random_scene(np.random.default_rng(0), data.SceneConfig(kind_weights=(("rings", 2.0),)))


def test_the_model_card_names_a_recipes_kind_weights():
    from gem_lite.clip.pretrain.model_card import _recipe_changes

    rings = (("ring", 4.0),)
    cfg = replace(pretrain.V3, scenes=replace(pretrain.V3.scenes, kind_weights=rings))
    assert "scene kind weights replaced: ring 4" in _recipe_changes(cfg.to_dict())
    assert "kind weights" not in _recipe_changes(pretrain.V3.to_dict())
