"""Relevancy metrics (``relevancy.metrics``) and the scenes they are measured on (``relevancy_report``)."""
from __future__ import annotations

import numpy as np
import pytest

from gem_lite.relevancy import metrics
from gem_lite.relevancy.metrics import argmax_on_target
from gem_lite.relevancy_report import find_scene, find_scenes, oracle_database, render_scenes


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
    every_other = find_scenes(env, TASK, "test", 2, lambda s: s.seed % 4 == 3)  # 10003, 10007
    assert [s.seed for s in every_other] == [10003, 10007]
    with pytest.raises(ValueError, match="only 1 of 2 scenes"):
        find_scenes(env, TASK, "test", 2, lambda s: s.seed == 10001, max_seeds=3)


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


# ---- outline targets: the area a zone's line encloses ----------------------
def _outline_scene(size: int = 40, side: int = 20, width: int = 2, angle: float = 0.3):
    """(size, size) segmentation: body 7 is a rotated square outline of ``side`` cells, the rest table (0)."""
    rows, cols = np.indices((size, size), dtype=float) - size / 2
    c, s = np.cos(angle), np.sin(angle)
    a, b = np.abs(c * rows + s * cols), np.abs(-s * rows + c * cols)  # the square's own axes
    edge = (np.maximum(a, b) <= side / 2) & (np.maximum(a, b) > side / 2 - width)
    return np.where(edge, 7, 0)


def _peak(shape, u, v):
    m = np.zeros(shape)
    m[u, v] = 1.0
    return m


def test_an_argmax_inside_an_outline_counts_only_when_the_target_is_an_outline():
    seg = _outline_scene()
    centre, corner = _peak(seg.shape, 20, 20), _peak(seg.shape, 2, 2)
    assert seg[20, 20] == 0  # the centre is table: the line alone does not hold it
    assert argmax_on_target(centre, seg, [7], outline=True)[1]
    assert not argmax_on_target(centre, seg, [7])[1]                # mutation control: the line only
    assert not argmax_on_target(corner, seg, [7], outline=True)[1]  # outside the square: a miss either way
    assert not argmax_on_target(centre, seg, [8], outline=True)[1]  # another body's outline


def test_an_argmax_on_unseen_cells_takes_the_nearest_seen_label():
    seg = np.zeros((30, 30), int)
    seg[8:22, 8:22] = 5           # a mug seen from above ...
    seg[11:19, 11:19] = -1        # ... whose inside no camera saw (8 x 8 cells)
    inside = _peak(seg.shape, 15, 15)
    assert argmax_on_target(inside, seg, [5])[1]       # the rim, 4 cells away, decides
    assert not argmax_on_target(inside, seg, [6])[1]   # control: another body
    seg[8:22, 8:22][seg[8:22, 8:22] == 5] = 0          # control: the same hole in bare table
    assert not argmax_on_target(inside, seg, [5])[1]


def test_a_miss_site_names_what_the_argmax_lies_on_and_how_far_the_target_is():
    seg = np.ones((30, 30), int)  # body 1: the table, unnamed
    seg[5:10, 5:10] = 5           # the target, "blue ring"
    seg[5:10, 20:25] = 6          # "red ring"
    seg[25, 25] = -1              # a cell no camera saw
    labels = {5: "blue ring", 6: "red ring"}
    site = lambda u, v: metrics.miss_site(_peak(seg.shape, u, v), seg, [5], labels, cell_m=0.01)
    assert site(7, 22) == ("red ring", pytest.approx(0.13))     # a colour mix-up, 13 cells right of the target
    assert site(20, 9) == ("unnamed body 1", pytest.approx(0.11))  # the empty table below it
    assert site(25, 25)[0] == "unseen"
    assert site(7, 7) == ("blue ring", 0.0)                     # control: on target, no distance
    assert metrics.miss_site(_peak(seg.shape, 7, 7), seg, [6], labels, 0.01) == ("blue ring", pytest.approx(0.13))


def test_enclosed_area_is_the_filled_rotated_square():
    seg = _outline_scene(angle=0.3)
    area = metrics.enclosed_area(seg == 7)
    assert area[seg == 7].all()
    filled = _outline_scene(width=20, angle=0.3) == 7  # the same square drawn solid
    assert abs(int(area.sum()) - int(filled.sum())) <= 0.05 * filled.sum(), (area.sum(), filled.sum())
    assert not area[0, 0] and not area[39, 39]


@pytest.mark.parametrize("task, outline", [("separating-piles-seen-colors", True), ("align-rope", True),
                                           (TASK, False)])
def test_env_marks_outline_targets_and_their_centre_is_on_target(env, task, outline):
    obs, info = env.reset(task, 10001, "test")
    assert info["place_outline"] is outline
    seg = obs.top_down.segmentation
    body = seg == info["place_bodies"][0]
    u, v = np.round(np.argwhere(body).mean(0)).astype(int)  # the first target's centre cell
    if outline:
        assert not body[u, v]  # an outline's centre is not on its line ...
    assert argmax_on_target(_peak(seg.shape, u, v), seg, info["place_bodies"], info["place_outline"])[1]


@pytest.mark.parametrize("task, pile", [("separating-piles-seen-colors", True), ("align-rope", False), (TASK, False)])
def test_a_gap_inside_a_pile_is_on_the_pick_target_only_for_a_pile(env, task, pile):
    obs, info = env.reset(task, 10001, "test")
    assert info["pick_outline"] is pile
    (bodies, outline), _ = metrics.role_targets(info)
    seg = obs.top_down.segmentation
    parts = np.isin(seg, bodies)
    gaps = metrics.enclosed_area(parts) & ~parts & (seg != -1)  # inside the hull, on no part
    if not pile:
        assert outline is False
        return
    assert gaps.sum() > parts.sum() // 2  # 50 loose blocks: a sizeable area between them
    u, v = np.argwhere(gaps)[len(np.argwhere(gaps)) // 2]
    assert argmax_on_target(_peak(seg.shape, u, v), seg, bodies, outline)[1]
    assert not argmax_on_target(_peak(seg.shape, u, v), seg, bodies, False)[1]  # control: the strict target
    far = np.argwhere(~metrics.enclosed_area(parts) & (seg != -1))[0]
    assert not argmax_on_target(_peak(seg.shape, *far), seg, bodies, outline)[1]


def test_a_hanoi_rings_hole_is_on_its_pick_target_and_the_stand_beside_it_is_not(env):
    obs, info = env.reset("towers-of-hanoi-seq-seen-colors", 1, "val")
    (bodies, outline), _ = metrics.role_targets(info)
    assert outline is True  # the phrase names the ring's disk
    seg = obs.top_down.segmentation
    ring = np.isin(seg, bodies)
    u, v = np.round(np.argwhere(ring).mean(0)).astype(int)  # the ring's centre: its hole, the rod below
    assert not ring[u, v] and seg[u, v] != -1
    assert argmax_on_target(_peak(seg.shape, u, v), seg, bodies, outline)[1]
    assert not argmax_on_target(_peak(seg.shape, u, v), seg, bodies, False)[1]  # control: the strict target
    stand = np.argwhere(np.isin(seg, info["place_bodies"]) | (seg == seg[u, v]))
    off = stand[np.hypot(*(stand - (u, v)).T) > 2 * np.ptp(np.argwhere(ring), axis=0).max()]
    assert len(off) and not argmax_on_target(_peak(seg.shape, *off[0]), seg, bodies, outline)[1]
