"""CLIP backend registry: names, the ClipBackend interface, offline failure, unknown words.

No test touches the network: real-model requests run with HF_HUB_OFFLINE=1, an empty Hugging Face
cache and sockets that raise on connect.
"""
from __future__ import annotations

import socket
import time

import huggingface_hub  # noqa: F401  (imported here so the timing below measures loading only)
import numpy as np
import open_clip
import pytest
import torch

from gem_lite.clip import backends
from gem_lite.clip.backends import BACKENDS, DEFAULT_BACKEND, BackendUnavailableError, load_backend


@pytest.fixture
def no_network(monkeypatch, tmp_path):
    """Offline mode, an empty HF cache, and any socket connection is a test failure."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "hub"))

    def refuse(self, *args, **kwargs):
        raise AssertionError(f"a test opened a network connection to {args}")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "connect_ex", refuse)
    backends.clear_cache()
    yield
    backends.clear_cache()


@pytest.fixture(scope="module")
def tiny():
    return load_backend("tiny-sim", "cpu")


def test_registry_has_the_required_models():
    assert BACKENDS["ViT-B-32/openai"].model_name == "ViT-B-32-quickgelu"  # QuickGELU, as OpenAI trained it
    assert BACKENDS["ViT-B-32/openai"].tag == "openai"
    assert BACKENDS["ViT-B-16/laion2b_s34b_b88k"].model_name == "ViT-B-16"
    assert BACKENDS["RN50/openai"].model_name == "RN50-quickgelu"
    assert "tiny-sim" in BACKENDS and BACKENDS["tiny-sim-v2"].model_name == "tiny-sim-v2"
    assert BACKENDS[DEFAULT_BACKEND].model_name == "tiny-sim-v3" and BACKENDS[DEFAULT_BACKEND].checkpoint.is_file()
    for spec in BACKENDS.values():  # every real tag is one open_clip knows
        if spec.tag is not None:
            assert spec.tag in open_clip.list_pretrained_tags_by_model(spec.model_name), spec.key


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match="valid names: tiny-sim, tiny-sim-v2, tiny-sim-v3, tiny-sim-v4, tiny-sim-v5, ViT-B-32/openai"):
        load_backend("ViT-B-32")


@pytest.mark.parametrize("name", ["ViT-B-32/openai", "ViT-B-16/laion2b_s34b_b88k", "RN50/openai"])
def test_offline_real_model_fails_fast_with_the_fixes(no_network, name):
    start = time.perf_counter()
    with pytest.raises(BackendUnavailableError) as err:
        load_backend(name, "cpu")
    assert time.perf_counter() - start < 2.0
    msg = str(err.value)
    assert "HF_HUB_OFFLINE=1" in msg and "not in the Hugging Face cache" in msg  # the cause
    assert "tiny-sim" in msg and "checkpoint=" in msg and "network" in msg      # the fixes
    assert "never falls back" in msg


def test_missing_local_checkpoint_is_an_error_not_a_fallback(no_network, tmp_path):
    with pytest.raises(BackendUnavailableError, match="does not exist"):
        load_backend("ViT-B-32/openai", "cpu", checkpoint=str(tmp_path / "nope.bin"))


def test_random_init_real_architecture_needs_no_network(no_network):
    b = load_backend("ViT-B-32/openai", "cpu", pretrained=False)
    assert (b.image_size, b.embed_dim, b.known_words) == (224, 512, None)
    e = b.encode_images(np.zeros((1, 40, 30, 3), np.uint8))
    assert e.shape == (1, 512) and b.unknown_words("a banana") == []


def test_tiny_sim_interface(tiny):
    assert (tiny.name, tiny.image_size, tiny.embed_dim, tiny.device) == ("tiny-sim", 32, 128, "cpu")
    assert 1.0 < tiny.logit_scale <= 100.0
    t = tiny.encode_text(["a red block", "the blue bowls", "pick up the green block"])
    assert t.shape == (3, 128) and t.dtype == torch.float32 and not t.requires_grad
    torch.testing.assert_close(t.norm(dim=1), torch.ones(3))
    rng = np.random.default_rng(0)
    imgs = rng.integers(0, 256, (300, 37, 23, 3), dtype=np.uint8)  # > one batch, odd size
    e = tiny.encode_images(imgs)
    assert e.shape == (300, 128) and e.dtype == torch.float32
    torch.testing.assert_close(e.norm(dim=1), torch.ones(300))
    torch.testing.assert_close(tiny.encode_images(torch.from_numpy(imgs[:4])), e[:4])  # torch input
    torch.testing.assert_close(tiny.encode_images([imgs[0], imgs[1, :20]])[0], e[0])  # ragged list
    assert load_backend("tiny-sim", "cpu") is tiny  # cached per (name, device)


@pytest.mark.parametrize("h,w", [(24, 24), (20, 31), (33, 40), (40, 25)])
def test_preprocess_squashes_like_the_antialiased_resize_it_was_trained_with(tiny, h, w):
    # preprocess skips antialiasing when it only enlarges; the pixels must not change for it
    img = np.random.default_rng(h * w).integers(0, 256, (3, h, w, 3), dtype=np.uint8)
    x = torch.from_numpy(img).permute(0, 3, 1, 2).float() / 255.0
    ref = torch.nn.functional.interpolate(x, size=(32, 32), mode="bilinear", align_corners=False, antialias=True)
    torch.testing.assert_close(tiny.preprocess(img), (ref - tiny._mean) / tiny._std, atol=1e-5, rtol=0)


def test_the_resnet_tower_encodes_with_its_batch_norms_folded_and_the_same_embeddings():
    v3 = load_backend("tiny-sim-v3", "cpu")
    bns = lambda m: sum(isinstance(x, torch.nn.BatchNorm2d) for x in m.modules())  # noqa: E731
    assert bns(v3._encode_image) == 0 and bns(v3.model) == 19  # folded copy; the model as loaded
    crops = np.random.default_rng(1).integers(0, 256, (40, 24, 24, 3), dtype=np.uint8)
    with torch.no_grad():
        reference = torch.nn.functional.normalize(v3.model.encode_image(v3.preprocess(crops)), dim=-1)
    torch.testing.assert_close(v3.encode_images(crops), reference, atol=1e-5, rtol=0)


def test_bad_images_are_rejected(tiny):
    with pytest.raises(ValueError, match="uint8"):
        tiny.encode_images(np.zeros((2, 32, 32, 3), np.float32))
    with pytest.raises(ValueError, match=r"\(N, h, w, 3\)"):
        tiny.encode_images(np.zeros((32, 32, 3), np.uint8))


def test_unknown_words_against_the_training_vocabulary(tiny):
    assert {"red", "orange", "white", "block", "blocks", "bowl", "bowls", "table", "ring", "mug", "handle",
            "box", "pentagon", "hole", "rope", "pile", "square", "lightest"} <= tiny.known_words
    assert tiny.unknown_words("put the red blocks in a blue bowl") == []  # the task's own instruction
    assert tiny.unknown_words("pick the red mug by its handle and place it in the brown box") == []
    assert tiny.unknown_words("Pick up the BANANA, then the banana and a mug!") == ["banana", "then"]
    assert tiny.unknown_words("the red block beside the bowl") == ["beside"]
