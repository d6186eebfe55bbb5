"""Figures of the generalisation studies and the multi-table trick (notebook 08, paper Sec. IV-C).

Every function draws and returns the ``Figure`` (built without pyplot, shown once by the notebook
display hook of ``figures.training``); conventions in ``figures.style`` (top-down: world +y up,
+x right).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from .models import draw_action_map
from .style import _clean, show_top_down

SEEN_COLOUR, UNSEEN_COLOUR = "lime", "red"


def plot_study_poses(tops: Sequence, poses: Sequence[np.ndarray], seen: Sequence[Sequence[int]],
                     titles: Sequence[str]):
    """One panel per axis: a top-down colormap (``TopDown``) of the scene at its first pose, and
    every one of the 12 mug poses ((12, 3): x, y metres, yaw rad) as a numbered arrow along the
    handle (the mug frame's +x) from a dot at the mug's centre (from around the mug when all 12
    share one place), green when training sees it, red when it does not."""
    fig = Figure(figsize=(3.6 * len(tops), 6))
    axes = fig.subplots(1, len(tops), squeeze=False)
    for ax, top, pose, seen_k, title in zip(axes[0], tops, poses, seen, titles):
        show_top_down(ax, top.colormap, top.grid)
        pose = np.asarray(pose)
        one_place = np.ptp(pose[:, :2], axis=0).max() < 1e-6  # rotations: long arrows around the mug
        length = 0.12 if one_place else 0.05  # m
        for k, (x, y, yaw) in enumerate(pose):
            color = SEEN_COLOUR if k in seen_k else UNSEEN_COLOUR
            start = 0.06 if one_place else 0.0  # start outside the mug so that it stays visible
            ax.annotate("", (x + length * np.cos(yaw), y + length * np.sin(yaw)),
                        (x + start * np.cos(yaw), y + start * np.sin(yaw)),
                        arrowprops=dict(arrowstyle="->", color=color, lw=1.5))
            if not one_place:
                ax.plot(x, y, "o", color=color, ms=4)
            ax.text(x + (length + 0.02) * np.cos(yaw), y + (length + 0.02) * np.sin(yaw), str(k), color=color,
                    fontsize=7, ha="center", va="center")  # beyond the arrow's tip
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("world x (m)")
    axes[0, 0].set_ylabel("world y (m)")
    fig.suptitle(f"{SEEN_COLOUR}: training poses, {UNSEEN_COLOUR}: unseen poses", fontsize=9)
    fig.tight_layout()
    return fig


def plot_object_set(top, xy, names: Sequence[str], title: str = ""):
    """The object set laid out on one table: a top-down colormap (``TopDown``) with each object's
    name under it; xy: (K, 2) world positions (m) of the K objects."""
    fig = Figure(figsize=(4.2, 6.5))
    ax = fig.subplots()
    show_top_down(ax, top.colormap, top.grid)
    for (x, y), name in zip(np.asarray(xy), names):
        ax.text(x, y - 0.06, name, color="white", ha="center", va="top", fontsize=7)
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def multi_table_figure(colormaps: Sequence[np.ndarray], pick_map, place_map, target: int, chosen: int,
                       title: str = ""):
    """The multi-table trick on one step: the K tables' (H, W, 3) top-down colormaps side by side
    (the union the policy sees, white lines between tables), the union's pick map and its place
    map with their argmax. target: the table holding the named object; chosen: the table of the
    union's pick argmax. Maps: (n, H, K W) logits, drawn in cells (column v across the union)."""
    union = np.concatenate(list(colormaps), axis=1)
    width = colormaps[0].shape[1]
    fig = Figure(figsize=(12, 6.2))
    axes = fig.subplots(1, 3)
    show_top_down(axes[0], union)
    axes[0].set_title(f"the union of {len(colormaps)} tables (named object on table {target})", fontsize=9)
    draw_action_map(axes[1], pick_map, union, label="pick")
    axes[1].set_title(f"pick map: argmax on table {chosen}", fontsize=9)
    draw_action_map(axes[2], place_map, union, color="cyan", label="place")
    axes[2].set_title("place map given the pick (the action reads it\non the pick's table only)", fontsize=9)
    for ax in axes:
        for k in range(1, len(colormaps)):
            ax.axvline(k * width - 0.5, color="white", lw=2)
        for k in range(len(colormaps)):
            ax.text((k + 0.5) * width, union.shape[0] - 12, f"table {k}", color="white", ha="center", fontsize=8)
        _clean(ax)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
