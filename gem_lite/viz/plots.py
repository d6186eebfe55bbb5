"""Matplotlib figures for the notebooks: every function draws, returns the ``Figure`` and computes
nothing a reader would need to check (the numbers come from the library; ``viz.lessons`` holds the
small experiments).

Conventions (``gem_lite.perception.geometry``): top-down arrays are (rows along world y, columns
along world x), drawn with ``imshow`` so row 0 (y_min) is at the top; world extents are passed so
the axes read in metres. Marks are given as (row u, column v) pixels unless a name says metres.
pyplot is imported inside each function, so importing this module never picks a backend (in a
notebook the inline backend shows the returned figure; tests run with Agg).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

TARGET_COLOUR = "white"
HIT_COLOUR, MISS_COLOUR, NEUTRAL_COLOUR = "lime", "red", "white"


def _plt():
    import matplotlib.pyplot as plt

    return plt


def _numpy(x) -> np.ndarray:
    """torch tensor or array -> numpy (CPU, detached)."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def world_extent(grid) -> tuple[float, float, float, float]:
    """imshow extent (left, right, bottom, top) in metres of a top-down grid: x right, y down."""
    b = np.asarray(grid.bounds)
    return float(b[0, 0]), float(b[0, 1]), float(b[1, 1]), float(b[1, 0])


def to_rgb(features, lim: float | None = None) -> np.ndarray:
    """(C, H, W) signed features -> (H, W, 3) float in [0, 1]: channels 0-2 (repeated if C < 3),
    scaled by one limit (default: their largest magnitude) so that zero is mid-grey in all three."""
    f = _numpy(features).astype(np.float64)
    if f.ndim != 3:
        raise ValueError(f"expected (C, H, W) features, got shape {f.shape}")
    f = f[[i % f.shape[0] for i in range(3)]]
    lim = max(float(np.abs(f).max()) if lim is None else float(lim), 1e-12)
    return np.clip(0.5 + 0.5 * f / lim, 0.0, 1.0).transpose(1, 2, 0)


def _clean(ax) -> None:
    ax.set_xticks([])
    ax.set_yticks([])


def plot_views(obs, depth: bool = True):
    """The camera views of an ``Observation``: RGB in the first row, metric depth in the second."""
    plt = _plt()
    views = obs.views
    rows = 2 if depth else 1
    fig, axes = plt.subplots(rows, len(views), figsize=(4.2 * len(views), 3.2 * rows), squeeze=False)
    for j, view in enumerate(views):
        h, w = view.rgb.shape[:2]
        axes[0, j].imshow(view.rgb)
        axes[0, j].set_title(f"{view.camera.name} ({h} x {w})")
        _clean(axes[0, j])
        if depth:
            im = axes[1, j].imshow(view.depth, cmap="magma")
            axes[1, j].set_title(f"{view.camera.name} depth (m)")
            fig.colorbar(im, ax=axes[1, j], fraction=0.035)
            _clean(axes[1, j])
    fig.tight_layout()
    return fig


def plot_top_down(top, title: str = ""):
    """The fused top-down ``TopDown`` maps: colormap and heightmap (cm), axes in world metres."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(7.5, 6.5))
    ext = world_extent(top.grid)
    axes[0].imshow(top.colormap, extent=ext)
    axes[0].set_title("colormap")
    im = axes[1].imshow(100 * top.heightmap, extent=ext, cmap="viridis")
    axes[1].set_title("heightmap (cm above the table)")
    fig.colorbar(im, ax=axes[1], fraction=0.07)
    for ax in axes:
        ax.set_xlabel("world x (m)")
    axes[0].set_ylabel("world y (m)  (row u grows downwards)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_episode(observations: Sequence, actions: Sequence, rewards: Sequence[float] | None = None):
    """Top-down colormap before each step, the pick (circle) and place (cross) of its action joined
    by an arrow, and the final state. Poses are drawn in world metres."""
    plt = _plt()
    n = len(observations)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 5.5), squeeze=False)
    for t, (ax, obs) in enumerate(zip(axes[0], observations)):
        top = obs.top_down
        ax.imshow(top.colormap, extent=world_extent(top.grid))
        _clean(ax)
        if t < len(actions):
            a = actions[t]
            (px, py), (qx, qy) = a.pick.position[:2], a.place.position[:2]
            ax.plot(px, py, "o", mfc="none", mec="black", ms=14, mew=2)
            ax.plot(qx, qy, "x", color="black", ms=14, mew=3)
            ax.annotate("", (qx, qy), (px, py), arrowprops=dict(arrowstyle="->", color="black", lw=1.5))
            reward = "" if rewards is None else f", reward {rewards[t]:+.2f}"
            ax.set_title(f"step {t}: pick o -> place x{reward}", fontsize=9)
        else:
            ax.set_title("final state", fontsize=9)
    fig.tight_layout()
    return fig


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
              cmap: str = "viridis", normalise: bool = True, panel_size: float = 3.2, extent=None):
    """A row (or grid) of 2-D maps with titles.

    background: an (H, W, 3) image drawn first (its own panel, "image"). target: (H, W) bool of
    the cells of the named object, outlined. argmax: mark each map's maximum, green when it lies
    on ``target`` (the ``relevancy.tool.argmax_on_target`` rule, without its hole tolerance),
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
        if m.ndim == 3:
            ax.imshow(m, extent=extent)
        else:
            kw = dict(vmin=0, vmax=1) if normalise else {}
            ax.imshow(m, cmap=cmap, extent=extent, **kw)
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
    """Grouped bars of (pick rate, place rate) per setting, in percent (``lessons.hit_rates``)."""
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
    ax.imshow(colormap)
    half = crop_size // 2
    for (u, v), phrase in zip(pixels, phrases):
        ax.add_patch(Rectangle((v - half - 0.5, u - half - 0.5), crop_size, crop_size, fill=False, ec="white", lw=1.5))
        ax.annotate(phrase, (v, u - half), xytext=(0, 3), textcoords="offset points", color="white",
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
        raise ValueError("no crops to draw: the database is empty")
    ncols = min(ncols, n)
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(1.6 * ncols, 1.9 * nrows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, crop, title in zip(axes.flat, crops[:n], titles[:n]):
        ax.imshow(crop)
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
    """``lessons.SweepResult`` per setting, one panel each: pick and place argmax-on-target rates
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


def plot_kernel_stack(stack, every: int = 1, ncols: int = 8):
    """Bins of one kernel stack (n, C, k, k) as RGB composites (``to_rgb``), titled with their yaw."""
    plt = _plt()
    s = _numpy(stack)
    n = s.shape[0]
    bins = list(range(0, n, every))
    ncols = min(ncols, len(bins))
    nrows = -(-len(bins) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(1.5 * ncols, 1.7 * nrows), squeeze=False)
    lim = float(np.abs(s).max())
    for ax in axes.flat:
        ax.axis("off")
    for ax, i in zip(axes.flat, bins):
        ax.imshow(to_rgb(s[i], lim))  # one scale for every bin
        ax.set_title(f"bin {i}: {360 * i / n:.0f} deg", fontsize=8)
    fig.tight_layout()
    return fig


def plot_action_map(logits, features=None, true_pose: tuple[float, float, int] | None = None, title: str = ""):
    """An (n, H, W) action map: the features (optional), the max over bins with its argmax, and the
    profile over bins at the argmax pixel. true_pose: (row, column, bin) to compare with."""
    plt = _plt()
    A = _numpy(logits)
    n = A.shape[0]
    i, u, v = np.unravel_index(int(np.argmax(A)), A.shape)
    panels = 3 if features is not None else 2
    fig, axes = plt.subplots(1, panels, figsize=(4 * panels, 3.6))
    k = 0
    if features is not None:
        axes[0].imshow(to_rgb(features))
        axes[0].set_title("features (channels 0-2)")
        _clean(axes[0])
        k = 1
    axes[k].imshow(A.max(0), cmap="viridis")
    axes[k].plot(v, u, "x", color="red", ms=10, mew=2.5, label=f"argmax (u={u}, v={v}, bin {i})")
    if true_pose is not None:
        axes[k].plot(true_pose[1], true_pose[0], "o", mfc="none", mec="white", ms=12, mew=1.5, label="true position")
    axes[k].legend(fontsize=7, loc="lower right")
    axes[k].set_title("max over bins")
    _clean(axes[k])
    ax = axes[k + 1]
    ax.bar(np.arange(n) * 360 / n, A[:, u, v], width=0.8 * 360 / n)
    if true_pose is not None:
        ax.axvline(true_pose[2] * 360 / n, color="black", ls="--", label="true angle")
        ax.legend(fontsize=7)
    ax.set_xlabel("bin angle (deg)")
    ax.set_title("map at the argmax pixel, per bin")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_argmax_track(image, poses: np.ndarray, found: np.ndarray, n_rotations: int):
    """Object poses (P, 3) (x = column, y = row, theta rad) against the argmax found (P, 3)
    (row, column, bin): positions over ``image``, and found vs true angle."""
    plt = _plt()
    poses, found = np.asarray(poses, float), np.asarray(found)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    axes[0].imshow(to_rgb(image) if np.ndim(image) == 3 and np.shape(image)[0] <= 8 else image)
    axes[0].plot(poses[:, 0], poses[:, 1], "o", mfc="none", mec="white", ms=12, mew=1.5, label="object placed at")
    axes[0].plot(found[:, 1], found[:, 0], "x", color="red", ms=9, mew=2, label="argmax")
    for t, (x, y, _) in enumerate(poses):
        axes[0].annotate(str(t), (x, y), xytext=(6, 6), textcoords="offset points", color="white", fontsize=8)
    axes[0].legend(fontsize=7, loc="lower right")
    axes[0].set_title("positions (first image as background)")
    _clean(axes[0])
    deg = 360.0 / n_rotations
    true = np.degrees(poses[:, 2]) % 360
    axes[1].plot(true, found[:, 2] * deg, "x", color="red", ms=9, mew=2, label="argmax bin angle")
    axes[1].plot([0, 360], [0, 360], color="grey", lw=1, label="found = true")
    axes[1].set_xlabel("object yaw (deg)")
    axes[1].set_ylabel("bin angle of the argmax (deg)")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_errors(angles: Sequence[float], errors: Sequence[float], c4_error: float | None = None,
                threshold: float | None = None):
    """Relative L2 equivariance error against the test angle (log scale)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    ax.semilogy(angles, np.maximum(errors, 1e-9), "o-", label="whole-map error at angle + shift")
    if c4_error is not None:
        ax.axhline(max(c4_error, 1e-9), color="green", ls=":", label=f"C4 error (rot90): {c4_error:.1e}")
    if threshold is not None:
        ax.axhline(threshold, color="black", ls="--", label=f"test threshold {threshold:g}")
    ax.set_xlabel("rotation angle (deg)")
    ax.set_ylabel("relative L2 error")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_report_bars(reports: Mapping[str, object], fields: Sequence[str] = ("success", "bin_exact",
                     "absolute_bin_within1", "angular_contrast")):
    """Grouped bars of ``EquivarianceReport`` fractions for several models (e.g. correct vs mutant)."""
    plt = _plt()
    names = list(reports)
    x = np.arange(len(fields))
    width = 0.8 / max(len(names), 1)
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    for j, name in enumerate(names):
        vals = [float(getattr(reports[name], f)) for f in fields]
        ax.bar(x + (j - (len(names) - 1) / 2) * width, vals, width, label=name)
    ax.set_xticks(x)
    ax.set_xticklabels(fields, fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
