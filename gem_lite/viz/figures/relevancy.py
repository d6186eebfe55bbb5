"""Figures of the relevancy notebooks (02, 03): patch grids, maps, point clouds, hit rates, crops.

Every function draws and returns the ``Figure`` and computes nothing a reader would need to check
(the numbers come from the library); conventions in ``figures.style``.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ...errors import InputError
from ...relevancy.metrics import argmax_on_target, enclosed_area, scene_targets
from .style import (HIT_COLOUR, MISS_COLOUR, NEUTRAL_COLOUR, TARGET_COLOUR, TOP_DOWN_ORIGIN, _clean, _numpy, _plt,
                    show_top_down)


def plot_patch_grid(image: np.ndarray, grid, highlight: tuple[int, int] = (2, 3), coverage: np.ndarray | None = None):
    """Where P puts its crops: every crop centre (dots), two neighbouring crops outlined (they are
    ``s`` apart and ``p`` wide), and optionally the coverage count of each pixel (``patches.coverage``)."""
    plt = _plt()
    from matplotlib.patches import Rectangle

    cols = 2 if coverage is not None else 1
    fig, axes = plt.subplots(1, cols, figsize=(6.5 * cols, 5), squeeze=False)
    ax = axes[0, 0]
    ax.imshow(image)
    cr, cc = grid.centres
    rr, ccc = np.meshgrid(cr, cc, indexing="ij")
    ax.plot(ccc.ravel(), rr.ravel(), ".", color="white", ms=3)
    i, j = highlight
    p, s = grid.patch_size, grid.stride
    for dj, colour in ((0, "yellow"), (1, "cyan")):
        r0, c0 = grid.rows[i], grid.cols[j + dj]
        ax.add_patch(Rectangle((c0 - 0.5, r0 - 0.5), p, p, fill=False, ec=colour, lw=2))
    ax.set_title(f"P: {grid.shape[0]} x {grid.shape[1]} crops, p = {p} px, stride s = {s} px")
    _clean(ax)
    if coverage is not None:
        im = axes[0, 1].imshow(coverage, cmap="Greys")
        axes[0, 1].set_title("crops covering each pixel")
        fig.colorbar(im, ax=axes[0, 1], fraction=0.035)
        _clean(axes[0, 1])
    fig.tight_layout()
    return fig


def plot_maps(maps: Mapping[str, np.ndarray | None], background: np.ndarray | None = None,
              target: np.ndarray | None = None, argmax: bool = True, ncols: int | None = None,
              cmap: str = "viridis", normalise: bool = True, panel_size: float = 3.2, extent=None,
              top_down: bool = True):
    """A row (or grid) of 2-D maps with titles.

    top_down: the maps are top-down arrays (drawn with ``TOP_DOWN_ORIGIN``); False for camera
    views, drawn as ordinary images.

    background: an (H, W, 3) image drawn first (its own panel, "image"). target: (H, W) bool of
    the cells of the named object, outlined. argmax: mark each map's maximum, green when it lies
    on ``target`` (the ``relevancy.metrics.argmax_on_target`` rule, without its hole tolerance),
    red when not, white without a target of the map's shape. A ``None`` map draws a "nothing retrieved" panel. normalise: share [0, 1].
    """
    plt = _plt()
    panels = ([("image", background)] if background is not None else []) + list(maps.items())
    ncols = ncols or len(panels)
    nrows = -(-len(panels) // ncols)
    first = next((m for _, m in panels if m is not None), None)
    aspect = 1.0 if first is None else first.shape[0] / first.shape[1]
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_size * ncols, panel_size * nrows * min(aspect, 2.2) + 0.6),
                             squeeze=False)
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    for ax, (name, m) in zip(axes.flat, panels):
        _clean(ax)
        ax.set_title(name, fontsize=9)
        if m is None:
            ax.text(0.5, 0.5, "no crop retrieved", ha="center", va="center", transform=ax.transAxes)
            continue
        m = _numpy(m)
        origin = TOP_DOWN_ORIGIN if top_down else "upper"
        if m.ndim == 3:
            ax.imshow(m, extent=extent, origin=origin)
        else:
            kw = dict(vmin=0, vmax=1) if normalise else {}
            ax.imshow(m, cmap=cmap, extent=extent, origin=origin, **kw)
            if argmax:
                u, v = np.unravel_index(int(np.nanargmax(m)), m.shape)
                if target is None or target.shape != m.shape:
                    colour = NEUTRAL_COLOUR  # nothing to judge the maximum against
                else:
                    colour = HIT_COLOUR if target[u, v] else MISS_COLOUR
                ax.plot(v, u, "x", color=colour, ms=10, mew=2.5)
        if target is not None and target.shape == m.shape[:2] and extent is None:
            ax.contour(target, levels=[0.5], colors=TARGET_COLOUR, linewidths=0.8)
    fig.tight_layout()
    return fig


def plot_point_cloud(points: np.ndarray, values: np.ndarray, max_points: int = 15000, seed: int = 0,
                     bounds=None, title: str = "labelled point cloud"):
    """3-D scatter of world points (N, 3) coloured by their value (N,), a fixed random subsample.

    bounds: optional (3, 2) metres; points outside are dropped (the floor beyond the table).
    """
    plt = _plt()
    pts, vals = np.asarray(points), np.asarray(values)
    keep = np.isfinite(vals)
    if bounds is not None:
        b = np.asarray(bounds)
        keep &= np.all((pts >= b[:, 0]) & (pts <= b[:, 1]), axis=1)
    idx = np.flatnonzero(keep)
    if len(idx) > max_points:
        idx = np.sort(np.random.default_rng(seed).choice(idx, max_points, replace=False))
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    sc = ax.scatter(pts[idx, 0], pts[idx, 1], pts[idx, 2], c=vals[idx], s=1, cmap="viridis")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=35, azim=-150)
    fig.colorbar(sc, ax=ax, fraction=0.03, label="relevancy (raw cosine)")
    ax.set_title(title)
    return fig


def plot_rates(rates: Mapping[str, tuple[float, float]], n_scenes: int, title: str = ""):
    """Grouped bars of (pick rate, place rate) per setting, in percent (``relevancy.metrics.hit_rates``)."""
    plt = _plt()
    names = list(rates)
    fig, ax = plt.subplots(figsize=(1.6 * len(names) + 2.5, 3.2))
    x = np.arange(len(names))
    for k, (role, offset) in enumerate((("pick phrase", -0.2), ("place phrase", 0.2))):
        ax.bar(x + offset, [100 * rates[n][k] for n in names], 0.4, label=role)
    ax.set_xticks(x)
    ax.set_xticklabels(names, fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel(f"argmax on target (%), {n_scenes} scenes")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


def plot_crop_sources(colormap: np.ndarray, pixels: Sequence[tuple[int, int]], phrases: Sequence[str],
                      crop_size: int, title: str = ""):
    """A top-down colormap with the square crop around each event pixel (row u, column v) and its phrase."""
    plt = _plt()
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(3.6, 6.2))
    show_top_down(ax, colormap)
    half = crop_size // 2
    for (u, v), phrase in zip(pixels, phrases):
        ax.add_patch(Rectangle((v - half - 0.5, u - half - 0.5), crop_size, crop_size, fill=False, ec="white", lw=1.5))
        ax.annotate(phrase, (v, u + half), xytext=(0, 3), textcoords="offset points", color="white",
                    ha="center", va="bottom", fontsize=8)
    ax.set_title(title, fontsize=9)
    _clean(ax)
    fig.tight_layout()
    return fig


def plot_crop_gallery(crops: np.ndarray, titles: Sequence[str], ncols: int = 8, max_crops: int = 24):
    """The first ``max_crops`` crops (N, c, c, 3) of a crop database with their phrases."""
    plt = _plt()
    n = min(len(crops), max_crops)
    if n == 0:
        raise InputError("no crops to draw: the database is empty")
    ncols = min(ncols, n)
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(1.6 * ncols, 1.9 * nrows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, crop, title in zip(axes.flat, crops[:n], titles[:n]):
        show_top_down(ax, crop)
        ax.set_title(title, fontsize=8)
    fig.tight_layout()
    return fig


def plot_retrieval(phrases: Sequence[str], best_scores: Sequence[float], best_phrases: Sequence[str],
                   threshold: float):
    """Eq. 2 for several queries: the best text-text cosine of each against the database keys.

    Drawn as 1 - cosine on a log axis (tiny-sim's cosines all crowd just below 1); bars left of
    the dashed line 1 - tau retrieve a crop (green), the others miss (red).
    """
    plt = _plt()
    gap = np.maximum(1.0 - np.asarray(best_scores, float), 1e-7)
    fig, ax = plt.subplots(figsize=(7.5, 0.45 * len(phrases) + 1.2))
    hit = gap <= 1.0 - threshold
    ax.barh(range(len(phrases)), gap, color=[HIT_COLOUR if h else MISS_COLOUR for h in hit])
    ax.axvline(1.0 - threshold, ls="--", color="black", label=f"1 - tau (tau = {threshold})")
    ax.set_xscale("log")
    ax.set_yticks(range(len(phrases)))
    ax.set_yticklabels([f"{q!r} -> {b!r}" for q, b in zip(phrases, best_phrases)], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("1 - best cosine(E_l, K_crop)   (smaller = closer)")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return fig


def plot_sweeps(results: Mapping[str, object]):
    """``relevancy.metrics.SweepResult`` per setting, one panel each: pick and place argmax-on-target rates
    against the text-visual ratio w, with the fraction of phrases that retrieved a crop."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(results), figsize=(4.3 * len(results), 3.4), squeeze=False, sharey=True)
    for ax, (name, r) in zip(axes[0], results.items()):
        ax.plot(r.ratios, 100 * r.pick, "o-", label="pick phrase")
        ax.plot(r.ratios, 100 * r.place, "s--", label="place phrase")
        ax.axvline(0.8, color="grey", lw=0.8, ls=":")
        ax.set_xlabel("ratio w (0 = visual only, 1 = textual only)", fontsize=8)
        ax.set_ylim(-5, 105)
        ax.set_title(f"{name}\ncrop retrieved for {100 * r.retrieved:.0f} % of phrases", fontsize=9)
    axes[0, 0].set_ylabel("argmax on target (%)")
    axes[0, 0].legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return fig


def plot_scene_relevancy(obs, maps, info: dict, title: str = ""):
    """Matplotlib figure: the views and top-down colormap, then per phrase its textual, visual and
    fused maps with the target outlined (white) and the argmax marked (x: green on target, red off)."""
    plt = _plt()
    seg = obs.top_down.segmentation
    fig, axes = plt.subplots(3, 4, figsize=(13, 12), gridspec_kw={"height_ratios": [0.8, 1.6, 1.6]})
    for ax, view in zip(axes[0], obs.views):
        ax.imshow(view.rgb)
        ax.set_title(view.camera.name)
    show_top_down(axes[0, 3], obs.top_down.colormap)
    axes[0, 3].set_title("top-down colormap")
    targets = scene_targets(info, maps.pick.phrase, maps.place.phrase)
    for row, pm, role in zip(axes[1:], (maps.pick, maps.place), ("pick", "place")):
        bodies, outline = targets[role]
        target = np.isin(seg, list(bodies or []))
        target = enclosed_area(target) if outline else target
        panels = [("textual (Eq. 1)", pm.textual), ("visual (Eqs. 2-3)", pm.visual), ("fused", pm.fused)]
        show_top_down(row[0], obs.top_down.colormap)
        row[0].contour(target, levels=[0.5], colors="white", linewidths=1)
        row[0].set_title(f"target: {pm.phrase!r}")
        for ax, (name, m) in zip(row[1:], panels):
            if m is None:
                ax.text(0.5, 0.5, "no crop retrieved\n(fused = textual)", ha="center", va="center")
                ax.set_title(name)
                continue
            show_top_down(ax, m, vmin=0, vmax=1, cmap="viridis")
            ax.contour(target, levels=[0.5], colors="white", linewidths=1)
            (u, v), hit = argmax_on_target(m, seg, bodies or [], outline)
            if bodies is None:  # another phrase than the scene's: no ground truth to score against
                ax.plot(v, u, "x", color=NEUTRAL_COLOUR, ms=12, mew=3)
                ax.set_title(f"{name}: not scored")
                continue
            ax.plot(v, u, "x", color="lime" if hit else "red", ms=12, mew=3)
            ax.set_title(f"{name}: {'on' if hit else 'off'} target")
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title)
    fig.tight_layout()
    return fig
