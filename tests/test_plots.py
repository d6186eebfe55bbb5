"""The notebooks' figures: ``viz.figures`` draws what it is given."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.colors as mcolors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

from gem_lite.models import rotation_stack  # noqa: E402
from gem_lite.perception.geometry import DEFAULT_GRID  # noqa: E402
from gem_lite.relevancy.metrics import SweepResult  # noqa: E402
from gem_lite.viz import figures  # noqa: E402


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
    assert (bottom, top) == (-0.5, 0.5)  # row 0 (y_min) is drawn at the bottom: world y up
    assert figures.TOP_DOWN_ORIGIN == "lower"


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
    sweep = SweepResult(np.array([0.0, 1.0]), np.array([0.5, 1.0]), np.array([1.0, 1.0]), 0.5)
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
