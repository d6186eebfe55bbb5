"""The bundled CLIP tells a task's object kinds apart (the issue's "kind-only phrase ranks the right
kind first on a few fixed renders per task"): for every labelled body of a task's first test
scenes, the extractor-sized top-down crop at its centre is scored against "the {kind}" for each
kind in that scene; the body's own kind must rank first often enough. A random-init model of the
same architecture is the mutation control: it falls below every bar.

Tasks whose scene labels are not kind names are left out: separating-piles labels each of its 50
small blocks "red block" (the CLIP knows them as a pile), towers-of-hanoi names the stand's parts
by their side. The bars are the default backend's measured shares less about 0.1 (put-block-in-bowl
1.00, packing-boxes-pairs 0.74, pick-object-part-in-box 1.00, assembling-kits-seq 0.80,
packing-shapes 0.94; the random-init model 0.09-0.44; the first bundled model, tiny-sim, 0.40 on
kits and 0.50 on packing-shapes).
"""
from __future__ import annotations

import numpy as np
import pytest

from gem_lite.clip.backends import DEFAULT_BACKEND, load_backend
from gem_lite.clip.pretrain.data import COLOR_NAMES
from gem_lite.relevancy.visual import crop_at

SHADES = ("lightest", "lighter", "middle", "darker", "darkest", "brown")
CROP = 32  # px, top-down: the extractor-sized crop the pretraining evaluates (train.EXTRACTOR_CROPS)
BARS = {  # task: share of bodies whose own kind must rank first
    "put-block-in-bowl-seen-colors": 0.9,
    "packing-boxes-pairs-seen-colors": 0.6,
    "pick-object-part-in-box-seen-colors": 0.9,
    "assembling-kits-seq-seen-colors": 0.65,
    "packing-shapes": 0.8,
}


def kind_of(label: str) -> str:
    """"red letter R shape hole" -> "letter R shape hole": the label without its colour or shade words."""
    words = [w for w in label.split() if w not in COLOR_NAMES and w not in SHADES]
    return " ".join(words)


def ranking_hits(env, backend, task: str, seeds=(10001, 10003, 10005)) -> list[bool]:
    """One verdict per labelled body of scenes with two or more kinds: its kind ranks first."""
    hits = []
    for seed in seeds:
        obs, _ = env.reset(task, seed, "test")
        labels = {b: kind_of(l) for b, l in env.labels.items() if kind_of(l)}
        kinds = sorted(set(labels.values()))
        if len(kinds) < 2:
            continue
        seg, colormap = obs.top_down.segmentation, obs.top_down.colormap
        bodies = [b for b in labels if (seg == b).any()]
        crops = [crop_at(colormap, tuple(np.round(np.argwhere(seg == b).mean(0)).astype(int)), CROP) for b in bodies]
        scores = backend.encode_images(np.stack(crops)).numpy() @ backend.encode_text([f"the {k}" for k in kinds]).numpy().T
        hits += [kinds[int(np.argmax(s))] == labels[b] for b, s in zip(bodies, scores)]
    return hits


@pytest.fixture(scope="module")
def backends():
    import torch

    torch.set_num_threads(1)
    return load_backend(DEFAULT_BACKEND, "cpu"), load_backend(DEFAULT_BACKEND, "cpu", pretrained=False)


@pytest.mark.parametrize("task", list(BARS))
def test_a_kind_only_phrase_ranks_the_right_kind_first(env, backends, task):
    trained, untrained = backends
    hits = ranking_hits(env, trained, task)
    assert len(hits) >= 6, f"{task}: only {len(hits)} labelled bodies in scenes with two kinds"
    assert np.mean(hits) >= BARS[task], (task, np.mean(hits), len(hits))
    assert np.mean(ranking_hits(env, untrained, task)) < BARS[task]  # mutation control: no training, no ranking
