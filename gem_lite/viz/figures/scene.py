"""Figures of the tabletop (notebook 01): camera views, top-down maps, task gallery, episodes.

Every function draws and returns the ``Figure``; conventions in ``figures.style``.
"""
from __future__ import annotations

import textwrap
from typing import Sequence

from .style import _clean, _plt, show_top_down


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
    show_top_down(axes[0], top.colormap, top.grid)
    axes[0].set_title("colormap")
    im = show_top_down(axes[1], 100 * top.heightmap, top.grid, cmap="viridis")
    axes[1].set_title("heightmap (cm above the table)")
    fig.colorbar(im, ax=axes[1], fraction=0.07)
    for ax in axes:
        ax.set_xlabel("world x (m)")
    axes[0].set_ylabel("world y (m)  (row u grows upwards)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_task_gallery(tops: Sequence, titles: Sequence[str], ncols: int = 5):
    """One fused top-down colormap per task (``TopDown`` records), titled by its instruction."""
    plt = _plt()
    nrows = -(-len(tops) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(2.6 * ncols, 4.6 * nrows), squeeze=False)
    for ax, top, title in zip(axes.flat, tops, titles):
        show_top_down(ax, top.colormap, top.grid)
        ax.set_title(textwrap.fill(title, 28), fontsize=8)
    for ax in axes.flat:
        _clean(ax)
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
        show_top_down(ax, top.colormap, top.grid)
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
