"""Relevancy metrics (``relevancy.metrics``) and the scenes they are measured on (``relevancy_report``)."""
from __future__ import annotations

import numpy as np
import pytest

from gem_lite.relevancy import metrics
from gem_lite.relevancy.metrics import argmax_on_target
from gem_lite.relevancy_report import find_scene, oracle_database, render_scenes


# ---- simulator + bundled tiny-sim ---------------------------------------
@pytest.fixture(scope="module")
def backend():
    from gem_lite.clip.backends import load_backend

    return load_backend("tiny-sim")


TASK = "put-block-in-bowl-seen-colors"


def test_render_and_find_scene(env):
    scenes_ = render_scenes(env, TASK, "test", 2)
    assert [s.seed for s in scenes_] == [10001, 10003]
    assert scenes_[0].goals.pick.endswith("block") and scenes_[0].goals.place.endswith("bowl")
    found = find_scene(env, TASK, "test", lambda s: s.seed == 10005)
    assert found.seed == 10005
    with pytest.raises(ValueError, match="first 2 seeds"):
        find_scene(env, TASK, "test", lambda s: False, max_seeds=2)


def test_best_matches_and_ratio_sweep(env, backend):
    from gem_lite.relevancy.extractor import RelevancyConfig, RelevancyExtractor
    from gem_lite.relevancy.visual import CropDatabase, retrieval_threshold

    tau = retrieval_threshold(backend)
    db = oracle_database(env, backend, TASK, 1, steps_per_demo=1)
    stored = db.phrases[0]
    matches = metrics.best_matches(db, backend, [stored, "purple bowl"], tau)
    assert (matches[0].phrase, matches[0].retrieved) == (stored, True) and matches[0].score > tau
    assert not matches[1].retrieved and matches[1].score < tau
    with pytest.raises(ValueError, match="empty"):
        metrics.best_matches(CropDatabase(backend.name, backend.embed_dim, 32), backend, ["red block"], tau)

    extractor = RelevancyExtractor(backend, RelevancyConfig(), db)
    scenes_ = render_scenes(env, TASK, "test", 2)
    sweep = metrics.ratio_sweep(extractor, scenes_, [0.0, 1.0], multi_view=False)
    assert [p for p, _ in sweep.lookups] == [p for s in scenes_ for p in (s.goals.pick, s.goals.place)]
    assert sweep.retrieved == np.mean([hit for _, hit in sweep.lookups])
    # w = 1 is the textual map alone: the same rates as hit_rates on the textual maps
    assert (sweep.pick[1], sweep.place[1]) == metrics.hit_rates(extractor, scenes_, "textual", multi_view=False)
    with pytest.raises(ValueError, match="kind"):
        metrics.hit_rates(extractor, scenes_, "texture")


def test_hit_rates_counts_on_target_argmaxes(env, backend):
    from gem_lite.relevancy.extractor import RelevancyExtractor

    extractor = RelevancyExtractor(backend)
    scenes_ = render_scenes(env, TASK, "test", 2)
    expected = np.mean([[argmax_on_target(extractor.textual_map(s.obs, phrase), s.obs.top_down.segmentation, bodies)[1]
                         for phrase, bodies in ((s.goals.pick, s.info["pick_bodies"]),
                                                (s.goals.place, s.info["place_bodies"]))] for s in scenes_], 0)
    assert metrics.hit_rates(extractor, scenes_, "textual") == (expected[0], expected[1])
