"""Matplotlib figures of kernel stacks, action maps and measured equivariance (notebook 04).

Every function draws and returns the ``Figure`` (conventions in ``figures.style``); the numbers
come from ``gem_lite.models`` (``models.equivariance``).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .style import _clean, _numpy, _plt, show_top_down, to_rgb

ARROW = 18  # cells; the yaw arrow's length on a 320 x 160 map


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
        show_top_down(ax, to_rgb(s[i], lim))  # one scale for every bin
        ax.set_title(f"bin {i}: {360 * i / n:.0f} deg", fontsize=8)
    fig.tight_layout()
    return fig


def draw_pose(ax, uv, yaw: float, color: str, label: str | None = None, arrow: float = ARROW) -> None:
    """A marker at (row u, column v) and an arrow along the tool yaw.

    World yaw turns x towards y; on the map x is the column and y the row, so the arrow's
    (d column, d row) is (cos yaw, sin yaw); with the top-down origin rows grow upwards, like y.
    """
    u, v = float(uv[0]), float(uv[1])
    ax.plot(v, u, "o", ms=7, mfc="none", mec=color, mew=2, label=label)
    ax.annotate("", xy=(v + arrow * np.cos(yaw), u + arrow * np.sin(yaw)), xytext=(v, u),
                arrowprops=dict(arrowstyle="->", color=color, lw=2))


def draw_action_map(ax, logits, background=None, color: str = "red", softmax: bool = True,
                    arrow: float = ARROW, label: str | None = None) -> tuple[int, int, int]:
    """The one action-map drawer: the max over rotations of an (n, H, W) map on ``ax``, its argmax
    marked with a circle and an arrow along that bin's yaw (bin i = 2 pi i / n). background: an
    (H, W, 3) top-down image under a translucent heat map. softmax: draw exp(max - its maximum)
    (logits), else the max itself (raw scores). Returns the argmax (row, column, bin)."""
    A = _numpy(logits).astype(np.float64)
    heat = A.max(0)
    if softmax:
        heat = np.exp(heat - heat.max())
        heat = heat / heat.max()
    if background is not None:
        show_top_down(ax, background)
        show_top_down(ax, heat, cmap="magma", alpha=0.6)
    else:
        show_top_down(ax, heat, cmap="viridis")
    i, u, v = np.unravel_index(int(np.argmax(A)), A.shape)
    draw_pose(ax, (u, v), 2 * np.pi * i / A.shape[0], color, label, arrow)
    return int(u), int(v), int(i)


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
        show_top_down(axes[0], to_rgb(features))
        axes[0].set_title("features (channels 0-2)")
        _clean(axes[0])
        k = 1
    draw_action_map(axes[k], A, color="red", softmax=False, arrow=A.shape[-1] / 8, label=f"argmax (u={u}, v={v}, bin {i})")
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
    show_top_down(axes[0], to_rgb(image) if np.ndim(image) == 3 and np.shape(image)[0] <= 8 else image)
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
