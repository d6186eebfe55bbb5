"""The notebooks' helpers: ``viz.plots`` draws what it is given, ``viz.lessons`` measures what it says."""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.colors as mcolors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

from gem_lite.models import PickModule, check_equivariance, rotation_stack, scenes  # noqa: E402
from gem_lite.perception.geometry import DEFAULT_GRID  # noqa: E402
from gem_lite.viz import figures, lessons  # noqa: E402


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def _marker_colours(ax) -> list[str]:
    return [mcolors.to_hex(line.get_color()) for line in ax.lines if line.get_marker() == "x"]


# ---- plots --------------------------------------------------------------------------------------------
def test_to_rgb_keeps_zero_grey_and_range():
    f = np.zeros((5, 4, 6))
    f[0, 1, 2], f[1, 2, 3] = 2.0, -1.0
    rgb = figures.to_rgb(f)
    assert rgb.shape == (4, 6, 3)
    assert rgb.min() >= 0 and rgb.max() <= 1
    assert rgb[0, 0].tolist() == [0.5, 0.5, 0.5]  # zero features are mid-grey
    assert rgb[1, 2, 0] == 1.0 and rgb[2, 3, 1] == 0.25  # one scale (the largest magnitude) for all three
    assert figures.to_rgb(np.ones((1, 2, 2)))[0, 0].tolist() == [1.0, 1.0, 1.0]  # one channel repeated
    with pytest.raises(ValueError, match=r"\(C, H, W\)"):
        figures.to_rgb(np.zeros((4, 4)))


def test_world_extent_matches_the_grid_convention():
    left, right, bottom, top = figures.world_extent(DEFAULT_GRID)
    assert (left, right) == (0.25, 0.75)  # columns run along x
    assert (top, bottom) == (-0.5, 0.5)  # row 0 (y_min) is drawn at the top


def test_plot_maps_marks_the_argmax_green_on_target_red_off_white_without():
    m = np.zeros((20, 10))
    m[5, 3] = 1.0
    on, off = np.zeros((20, 10), bool), np.zeros((20, 10), bool)
    on[4:7, 2:5], off[10:12, 7:9] = True, True
    assert _marker_colours(figures.plot_maps({"a": m}, target=on).axes[0]) == [mcolors.to_hex("lime")]
    assert _marker_colours(figures.plot_maps({"a": m}, target=off).axes[0]) == [mcolors.to_hex("red")]
    assert _marker_colours(figures.plot_maps({"a": m}).axes[0]) == [mcolors.to_hex("white")]
    line = figures.plot_maps({"a": m}, target=on).axes[0].lines[0]
    assert (line.get_xdata()[0], line.get_ydata()[0]) == (3, 5)  # (column, row) of the maximum


def test_plot_maps_layout_and_missing_map():
    fig = figures.plot_maps({"x": np.random.default_rng(0).random((8, 8)), "none": None},
                          background=np.zeros((8, 8, 3)), ncols=2)
    assert len(fig.axes) == 4  # image + two maps on a 2 x 2 grid, the fourth switched off
    assert "no crop retrieved" in [t.get_text() for t in fig.axes[2].texts]


def test_kernel_stack_and_action_map_figures():
    stack = rotation_stack(torch.randn(1, 3, 7, 7), 8)[0]
    fig = figures.plot_kernel_stack(stack, every=2, ncols=4)
    assert [ax.get_title() for ax in fig.axes] == ["bin 0: 0 deg", "bin 2: 90 deg", "bin 4: 180 deg", "bin 6: 270 deg"]
    A = torch.zeros(8, 12, 10)
    A[3, 4, 7] = 1.0
    fig = figures.plot_action_map(A, features=torch.randn(3, 12, 10), true_pose=(4, 7, 3))
    assert len(fig.axes) == 3
    assert "argmax (u=4, v=7, bin 3)" in [t.get_text() for t in fig.axes[1].get_legend().get_texts()]


def test_plot_retrieval_colours_hits_and_misses():
    fig = figures.plot_retrieval(["red block", "red"], [0.99999, 0.9990], ["red block", "red block"], 0.9992)
    colours = [mcolors.to_hex(p.get_facecolor()) for p in fig.axes[0].patches]
    assert colours == [mcolors.to_hex("lime"), mcolors.to_hex("red")]


def test_other_figures_draw(tmp_path):
    rng = np.random.default_rng(0)
    sweep = lessons.SweepResult(np.array([0.0, 1.0]), np.array([0.5, 1.0]), np.array([1.0, 1.0]), 0.5)
    figs = [figures.plot_sweeps({"a": sweep, "b": sweep}),
            figures.plot_rates({"one": (0.5, 1.0), "two": (1.0, 0.0)}, 3),
            figures.plot_crop_gallery(rng.integers(0, 255, (3, 8, 8, 3), dtype=np.uint8), ["a", "b", "c"]),
            figures.plot_crop_sources(np.zeros((40, 20, 3), np.uint8), [(10, 5)], ["red block"], 8),
            figures.plot_point_cloud(rng.random((500, 3)), rng.random(500), max_points=100),
            figures.plot_errors([30, 90], [0.02, 1e-7], c4_error=1e-7, threshold=0.05),
            figures.plot_argmax_track(torch.randn(3, 16, 16), np.array([[4.0, 5.0, 0.0]]), np.array([[5, 4, 0]]), 8)]
    for i, fig in enumerate(figs):
        fig.savefig(tmp_path / f"{i}.png")
    with pytest.raises(ValueError, match="empty"):
        figures.plot_crop_gallery(np.zeros((0, 8, 8, 3), np.uint8), [])


def test_task_gallery_draws_one_titled_map_per_task():
    from gem_lite.perception.observation import TopDown

    tops = [TopDown(np.full((320, 160, 3), 40 * i, np.uint8), np.zeros((320, 160), np.float32),
                    np.zeros((320, 160), np.int32), DEFAULT_GRID) for i in range(7)]
    fig = figures.plot_task_gallery(tops, [f"task {i}: do thing {i}" for i in range(7)], ncols=4)
    drawn = [ax for ax in fig.axes if ax.images]
    assert len(fig.axes) == 8 and len(drawn) == 7  # a 2 x 4 grid, the last panel empty
    assert [ax.get_title() for ax in drawn] == [f"task {i}: do thing {i}" for i in range(7)]
    assert drawn[3].images[0].get_array()[0, 0, 0] == 120


# ---- lessons: equivariance helpers ----------------------------------------------------------------
def test_track_argmax_finds_the_object_pose():
    n, k, size = 16, 13, 40
    rng = np.random.default_rng(1)
    r = (k - 1) / 2
    obj = scenes.chiral_object(rng, 8, 0.6 * r)
    stack = rotation_stack(scenes.render(scenes.posed(obj, r, r, 0.0), (k, k))[None], n)
    poses = [(20.0, 12.0, 2 * math.pi * 3 / n), (12.0, 27.0, 2 * math.pi * 10 / n)]
    found = lessons.track_argmax(stack, obj, poses, (size, size))
    assert found.tolist() == [[12, 20, 3], [27, 12, 10]]  # (row, column, bin) = (y, x, theta bin)


def test_angle_offset_mutant_rolls_the_stack_and_fails_only_the_absolute_test():
    torch.manual_seed(0)
    model = PickModule(lessons.small_pick_config(n_rotations=16, kernel_size=11))
    mutant = lessons.with_angle_offset(model, bins=2)
    text = torch.nn.functional.normalize(torch.randn(1, model.config.text_dim), dim=-1)
    with torch.no_grad():
        assert torch.equal(mutant.kernel(text), torch.roll(model.kernel(text), 2, 1))
    assert model.kappa.__class__.__name__ == "SteerableKernel"  # the original is left untouched
    good, bad = (check_equivariance(m, text, n_trials=6, seed=0) for m in (model, mutant))
    assert good.passed()
    assert bad.c4_error < 1e-4 and bad.success >= 0.9  # relative measures cannot see it
    assert bad.absolute_bin_within1 < 0.5 and not bad.passed()


# ---- lessons: relevancy helpers (simulator + bundled tiny-sim) ---------------------------------------
@pytest.fixture(scope="module")
def backend():
    from gem_lite.clip.backends import load_backend

    return load_backend("tiny-sim")


TASK = "put-block-in-bowl-seen-colors"


def test_render_and_find_scene(env):
    scenes_ = lessons.render_scenes(env, TASK, "test", 2)
    assert [s.seed for s in scenes_] == [10001, 10003]
    assert scenes_[0].goals.pick.endswith("block") and scenes_[0].goals.place.endswith("bowl")
    found = lessons.find_scene(env, TASK, "test", lambda s: s.seed == 10005)
    assert found.seed == 10005
    with pytest.raises(ValueError, match="first 2 seeds"):
        lessons.find_scene(env, TASK, "test", lambda s: False, max_seeds=2)


def test_best_matches_and_ratio_sweep(env, backend):
    from gem_lite.relevancy.extractor import RelevancyConfig, RelevancyExtractor
    from gem_lite.relevancy_report import oracle_database
    from gem_lite.relevancy.visual import CropDatabase, retrieval_threshold

    tau = retrieval_threshold(backend)
    db = oracle_database(env, backend, TASK, 1, steps_per_demo=1)
    stored = db.phrases[0]
    matches = lessons.best_matches(db, backend, [stored, "purple bowl"], tau)
    assert (matches[0].phrase, matches[0].retrieved) == (stored, True) and matches[0].score > tau
    assert not matches[1].retrieved and matches[1].score < tau
    with pytest.raises(ValueError, match="empty"):
        lessons.best_matches(CropDatabase(backend.name, backend.embed_dim, 32), backend, ["red block"], tau)

    extractor = RelevancyExtractor(backend, RelevancyConfig(), db)
    scenes_ = lessons.render_scenes(env, TASK, "test", 2)
    sweep = lessons.ratio_sweep(extractor, scenes_, [0.0, 1.0], multi_view=False)
    assert [p for p, _ in sweep.lookups] == [p for s in scenes_ for p in (s.goals.pick, s.goals.place)]
    assert sweep.retrieved == np.mean([hit for _, hit in sweep.lookups])
    # w = 1 is the textual map alone: the same rates as hit_rates on the textual maps
    assert (sweep.pick[1], sweep.place[1]) == lessons.hit_rates(extractor, scenes_, "textual", multi_view=False)
    with pytest.raises(ValueError, match="kind"):
        lessons.hit_rates(extractor, scenes_, "texture")


def test_hit_rates_counts_on_target_argmaxes(env, backend):
    from gem_lite.relevancy.extractor import RelevancyExtractor
    from gem_lite.relevancy_report import argmax_on_target

    extractor = RelevancyExtractor(backend)
    scenes_ = lessons.render_scenes(env, TASK, "test", 2)
    expected = np.mean([[argmax_on_target(extractor.textual_map(s.obs, phrase), s.obs.top_down.segmentation, bodies)[1]
                         for phrase, bodies in ((s.goals.pick, s.info["pick_bodies"]),
                                                (s.goals.place, s.info["place_bodies"]))] for s in scenes_], 0)
    assert lessons.hit_rates(extractor, scenes_, "textual") == (expected[0], expected[1])
