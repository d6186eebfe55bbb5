"""Matplotlib figures for the training and evaluation notebooks (05, 06) and the playground (07).

Every function draws on axes it is given or on a new ``matplotlib.figure.Figure`` (never pyplot
state, so a loop of redraws leaves no open figures) and returns the figure. Maps are drawn on the
top-down grid as stored: rows along world y, columns along world x, (row, column) = (u, v).

    draw_labels(ax, colormap, pick_uv, pick_yaw, place_uv, place_yaw)   demo labels on the map
    augmentation_figure(sample, copies)                                 a sample and its SE(2) copies
    learning_curve_figure(history)                                      train + val loss
    action_maps_figure(colormap, decisions)                             pick / place maps per model
    relevancy_figure(colormap, relevancy)                               textual, visual, fused
    turns_figure(turns, checks)                                         the pick following a turned object
    scores_figure(scores), sample_efficiency_figure(results)            notebook 06
"""
from __future__ import annotations

import io

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from ...training.augment import TopDownSample
from ...training.trainer import learning_curve
from .models import draw_action_map, draw_pose
from .style import show_top_down, to_rgb

PICK_COLOR, PLACE_COLOR = "#00e5ff", "#ff3d00"


def to_png(fig: Figure, dpi: int = 80) -> bytes:
    """PNG bytes of a figure (for ``ipywidgets.Image`` and for tests)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return buf.getvalue()


def _display_figures_in_notebooks() -> None:
    """Let IPython show a returned ``Figure`` as a PNG.

    The figures here are built without pyplot, so the notebook's inline backend is never loaded and
    never registers that display: a cell ending in such a figure would print only
    ``<Figure size 630x440 with 3 Axes>``. Outside IPython this does nothing.
    """
    try:
        from IPython import get_ipython
    except ImportError:
        return
    shell = get_ipython()
    if shell is not None and hasattr(shell, "display_formatter"):
        shell.display_formatter.formatters["image/png"].for_type(Figure, lambda fig: to_png(fig, dpi=100))


_display_figures_in_notebooks()


def _colormap(sample_or_map) -> np.ndarray:
    """(H, W, 3) float RGB in [0, 1] of a TopDownSample or of an (H, W, 3) uint8 colormap."""
    if isinstance(sample_or_map, TopDownSample):
        return sample_or_map.rgbd[:3].permute(1, 2, 0).clamp(0, 1).numpy()
    arr = np.asarray(sample_or_map)
    return arr / 255.0 if arr.dtype == np.uint8 else arr


def show_map(ax, colormap, title: str = "") -> None:
    show_top_down(ax, _colormap(colormap))
    ax.set_title(title, fontsize=9)
    ax.set_axis_off()


def draw_labels(ax, colormap, pick_uv, pick_yaw: float, place_uv, place_yaw: float, title: str = "") -> None:
    """The demonstrated pick (cyan) and place (red) cells with their yaws on the top-down map."""
    show_map(ax, colormap, title)
    draw_pose(ax, pick_uv, pick_yaw, PICK_COLOR, "pick")
    draw_pose(ax, place_uv, place_yaw, PLACE_COLOR, "place")


def draw_sample(ax, sample: TopDownSample, title: str = "") -> None:
    """A training sample with its labels (place yaw = pick yaw + the stored delta)."""
    draw_labels(ax, sample, sample.pick_uv, sample.pick_yaw, sample.place_uv,
                sample.pick_yaw + sample.place_delta, title)


def augmentation_figure(sample: TopDownSample, copies: list[tuple[str, TopDownSample]]) -> Figure:
    """The original sample and its augmented copies (title, sample), labels drawn on each."""
    fig = Figure(figsize=(2.0 * (len(copies) + 1), 4.2))
    axes = fig.subplots(1, len(copies) + 1)
    draw_sample(axes[0], sample, "original")
    for ax, (title, moved) in zip(axes[1:], copies):
        draw_sample(ax, moved, title)
    axes[0].legend(loc="lower left", fontsize=7)
    return fig


def learning_curve_figure(history: list[dict], window: int = 10, title: str = "") -> Figure:
    """Per-step training loss (faint), its moving average, and the validation loss (markers)."""
    fig = Figure(figsize=(6, 3.2))
    ax = fig.subplots()
    steps = [h["step"] for h in history]
    ax.plot(steps, [h["loss"] for h in history], color="tab:blue", alpha=0.3, lw=1, label="train (per step)")
    s, smooth = learning_curve(history, window)
    ax.plot(s, smooth, color="tab:blue", lw=2, label=f"train ({window}-step mean)")
    val = [(h["step"], h["val_loss"]) for h in history if "val_loss" in h]
    if val:
        ax.plot(*zip(*val), "o-", color="tab:orange", label="validation")
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("cross-entropy (pick + place)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def language_kernels_figure(kernels: dict[str, np.ndarray], every: int = 4) -> Figure:
    """psi(l) of a trained pick module for several phrases, on one colour scale.

    kernels: {phrase: (n, C, k, k) kappa(l) stack}. Rows: one per phrase, then (for two phrases) their
    difference; columns: every ``every``-th rotation bin (channels 0-2 as RGB, ``style.to_rgb``).
    """
    names = list(kernels)
    stacks = [np.asarray(kernels[p]) for p in names]
    rows = stacks + ([stacks[0] - stacks[1]] if len(stacks) == 2 else [])
    titles = [f"'{p}'" for p in names] + ([f"'{names[0]}' - '{names[1]}'"] if len(stacks) == 2 else [])
    n = stacks[0].shape[0]
    bins = list(range(0, n, every))
    lim = max(float(np.abs(r[:, :3]).max()) for r in rows)
    fig = Figure(figsize=(1.5 * len(bins) + 1.2, 1.6 * len(rows)))
    axes = np.atleast_2d(fig.subplots(len(rows), len(bins), squeeze=False))
    for r, (stack, title) in enumerate(zip(rows, titles)):
        for c, i in enumerate(bins):
            ax = axes[r, c]
            show_top_down(ax, to_rgb(stack[i], lim))
            ax.set_xticks([]), ax.set_yticks([])
            if r == 0:
                ax.set_title(f"bin {i}: {360 * i / n:.0f} deg", fontsize=8)
        axes[r, 0].set_ylabel(title, fontsize=8)
    fig.tight_layout()
    return fig


def action_maps_figure(colormap, decisions: dict, suptitle: str = "") -> Figure:
    """One column pair (pick, place) per entry of ``decisions`` {name: Decision}."""
    fig = Figure(figsize=(2.2 * 2 * len(decisions), 4.4))
    axes = np.atleast_1d(fig.subplots(1, 2 * len(decisions)))
    for k, (name, d) in enumerate(decisions.items()):
        for ax, role, logits, color in ((axes[2 * k], "pick", d.pick_map, PICK_COLOR),
                                        (axes[2 * k + 1], "place", d.place_map, PLACE_COLOR)):
            draw_action_map(ax, logits, _colormap(colormap), color)
            ax.set_title(f"{name}: {role}", fontsize=9)
            ax.set_axis_off()
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    return fig


def relevancy_figure(colormap, relevancy, suptitle: str = "") -> Figure:
    """Rows pick / place; columns: scene, textual (titled with its raw peak cosine), visual (with the
    retrieved crop's phrase and score; blank on a retrieval miss), fused; maps in [0, 1]."""
    fig = Figure(figsize=(8, 7.6))
    axes = fig.subplots(2, 4)
    for row, (role, maps) in enumerate((("pick", relevancy.pick), ("place", relevancy.place))):
        show_map(axes[row, 0], colormap, f"{role}: '{maps.phrase}'")
        hit = maps.retrieval
        titles = (f"textual, max cos {maps.peak_cosine:.2f}",  # the raw scale behind the [0, 1] map
                  "visual" if hit is None else f"visual: crop '{hit.phrase}' ({hit.score:.2f})", "fused")
        for col, (name, m) in enumerate(zip(titles, (maps.textual, maps.visual, maps.fused)), start=1):
            ax = axes[row, col]
            ax.set_axis_off()
            if m is None:
                ax.set_title("visual: no crop retrieved", fontsize=9)
                continue
            show_top_down(ax, m, cmap="viridis", vmin=0, vmax=1)
            u, v = np.unravel_index(np.argmax(m), m.shape)
            ax.plot(v, u, "+", color="white", ms=12, mew=2)
            ax.set_title(name, fontsize=9)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    return fig


OBJECT_COLOR = "white"
TURN_WINDOW = 32
"""cells (3.125 mm each): half the side of the square each ``turns_figure`` panel shows around the object."""


def turns_figure(turns: list, checks: list, title: str = "") -> Figure:
    """The equivariance demo of notebook 07: the whole scene (the turned object boxed), then one
    close-up per turn of the top-down map around the object, with the object's yaw (white, dashed:
    its +x axis, a mug's handle) and GEM's pick position and angle (cyan).

    turns: ``playground.Turn`` records, the first the reference; checks: the ``playground.TurnCheck``
    of every later turn against the first (titled 'followed' or what failed).
    """
    fig = Figure(figsize=(2.3 * (len(turns) + 1), 3.0))
    axes = fig.subplots(1, len(turns) + 1)
    first, w = turns[0], TURN_WINDOW
    show_map(axes[0], first.colormap, "the scene")
    u0, v0 = first.object_uv
    axes[0].add_patch(Rectangle((v0 - w, u0 - w), 2 * w, 2 * w, fill=False, ec=PICK_COLOR, lw=1.5))
    for k, (ax, turn) in enumerate(zip(axes[1:], turns)):
        outcome = "reference" if k == 0 else _turn_outcome(checks[k - 1])
        show_map(ax, turn.colormap, f"turned {turn.degrees:.0f} deg: {outcome}\n"
                                    f"pick yaw {np.rad2deg(turn.pick_yaw) % 360:.0f} deg")
        u, v = turn.object_uv
        ax.set_xlim(v - w, v + w), ax.set_ylim(u - w, u + w)
        ax.annotate("", xy=(v + 0.6 * w * np.cos(turn.object_yaw), u + 0.6 * w * np.sin(turn.object_yaw)),
                    xytext=(v, u), arrowprops=dict(arrowstyle="->", color=OBJECT_COLOR, lw=1.5, ls="--"))
        draw_pose(ax, turn.pick_uv, turn.pick_yaw, PICK_COLOR, "GEM pick" if k == 0 else None, arrow=0.5 * w)
    axes[1].legend(loc="lower left", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def _turn_outcome(check) -> str:
    """A ``TurnCheck`` in words: 'followed', or the first thing that failed."""
    if check.followed:
        return "followed"
    if not check.rotated:
        return "not rotated"
    if not check.on_object:
        return "pick off the object"
    return f"angle off by {np.rad2deg(check.angle_error):.0f} deg"


def scores_figure(scores: dict[str, dict[str, float]], title: str = "") -> Figure:
    """Grouped bars: {model: {variant: score}}."""
    fig = Figure(figsize=(6, 3.2))
    ax = fig.subplots()
    models = list(scores)
    variants = sorted({v for s in scores.values() for v in s})
    width = 0.8 / max(1, len(variants))
    for j, variant in enumerate(variants):
        xs = np.arange(len(models)) + (j - (len(variants) - 1) / 2) * width
        values = [scores[m].get(variant, np.nan) for m in models]
        bars = ax.bar(xs, values, width, label=variant)
        ax.bar_label(bars, fmt="%.0f", fontsize=8)
    ax.set_xticks(np.arange(len(models)), models)
    ax.set_ylim(0, 105)
    ax.set_ylabel("score (100 x mean reward)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def sample_efficiency_figure(results: dict, names: dict[str, str] | None = None, title: str = "") -> Figure:
    """Score against demonstrations, one line per (model, variant), from the benchmark's
    ``results.json`` layout: {"<model>-<n_demos>": {"scores": {variant: score}}}."""
    fig = Figure(figsize=(6, 3.4))
    ax = fig.subplots()
    curves: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for key, entry in results.items():
        model, n = key.rsplit("-", 1)
        for variant, score in entry["scores"].items():
            curves.setdefault((model, variant), []).append((int(n), float(score)))
    colors = {}
    for (model, variant), points in sorted(curves.items()):
        points.sort()
        color = colors.setdefault(model, f"C{len(colors)}")
        label = f"{(names or {}).get(model, model)}, {variant}"
        ax.plot(*zip(*points), "o-" if variant.startswith("seen") else "s--", color=color, label=label)
    ax.set_xlabel("training demonstrations")
    ax.set_ylabel("score (100 x mean reward)")
    ax.set_ylim(-5, 105)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


__all__ = ["action_maps_figure", "augmentation_figure", "draw_labels", "draw_sample",
           "learning_curve_figure", "relevancy_figure", "sample_efficiency_figure", "scores_figure",
           "show_map", "to_png", "turns_figure"]


def loss_figure(probs, cell, counted, title: str = "") -> Figure:
    """The pick loss on one example: ``probs`` (n, h, w) softmax of the native map over every cell and
    bin, ``cell`` (row, col) the demonstrated cell on that grid, ``counted`` (n,) bool the bins the
    loss counts as that grasp (``models.actions.symmetric_bins``). Left: the probability summed over
    bins (log scale), the label's cell marked; right: each bin's probability at that cell."""
    p = np.asarray(probs, dtype=np.float64)
    counted = np.asarray(counted, dtype=bool)
    u, v = int(cell[0]), int(cell[1])
    fig = Figure(figsize=(8.5, 4.2))
    ax_map, ax_bins = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.6]})
    show_top_down(ax_map, np.log10(p.sum(0) + 1e-12), cmap="magma")
    ax_map.plot(v, u, "o", ms=9, mfc="none", mec=PICK_COLOR, mew=2)
    ax_map.set_title("log10 p(cell), summed over bins", fontsize=9)
    ax_map.set_axis_off()
    n = len(p)
    ax_bins.bar(np.arange(n), p[:, u, v], color=[PICK_COLOR if c else "0.7" for c in counted])
    ax_bins.set_xticks(range(0, n, max(1, n // 8)), [f"{360 * i / n:.0f}" for i in range(0, n, max(1, n // 8))])
    ax_bins.set_xlabel("pick yaw bin (deg); coloured: the bins the loss counts")
    ax_bins.set_ylabel("p(label cell, bin)")
    ax_bins.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig
