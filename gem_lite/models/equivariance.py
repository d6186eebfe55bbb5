"""Measured equivariance of the GEM heads: the numbers behind Eq. 4 (pick) and Eq. 5 (place).

``check_equivariance(model)`` returns an ``EquivarianceReport`` of errors, not a verdict; tests and
notebooks compare them with thresholds (``report.passed()``). What it measures, on feature maps
fed straight into the head (kernel stack + correlation + upsampling), because the plain UNet in
front of the head is not rotation-equivariant (the paper's proof assumes equivariant features):

* ``c4_error``: rotate random features by 90/180/270 deg (exact ``rot90``); the map must rotate and
  its angle axis roll by n/4 per quarter turn. Max relative L2 over the three; ~1e-7 when correct.
* ``arbitrary_error``: an analytic blob scene moved by g = (angle, shift); relative L2 between the
  new map and the old map moved by g (angle axis rolled, pixels resampled) inside the interior.
* argmax trials: a chiral object (and its mirrored twin as a distractor) on a background; moving
  the object by g must move the argmax by g: ``success`` = fraction within ``px_tol`` action pixels
  and 1 bin. For the place module both sides of Eq. 5: the placement moved by g (``success``) and
  the picked object rotated in place (``pick_side_success``, bin must shift by -angle).
* absolute errors: argmax vs the object's true pose; this is what catches a constant angle offset
  or a mirrored convention, which every relative measure above passes.
* ``angular_contrast``: how much the map varies over bins at the argmax (a non-triviality guard:
  an isotropic kernel scores ~0 here while passing every relative test).

Beside the check, for notebook 04 and the tests: ``track_argmax`` (where a kernel stack's argmax
lands as one object moves and turns), the mutation control ``AngleOffsetKernel`` /
``with_angle_offset`` (a constant angle offset: only the absolute test sees it) and
``small_pick_config`` / ``small_place_config`` (the heads the checks run on).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from . import scenes
from .actions import decode_action
from .pick import PickConfig, PickModule
from .place import PlaceConfig, PlaceModule
from .rotation import correlate, rot90
from .steerable_kernel import SteerableKernel


@dataclass(frozen=True)
class EquivarianceReport:
    module: str                  # "pick" or "place"
    c4_error: float              # max relative L2 over 90/180/270 deg (exact operations)
    arbitrary_error: float       # relative L2 of the whole map at angle_deg + shift (interior)
    angle_deg: float             # the angle actually used (snapped to a whole number of bins)
    success: float               # fraction of trials within px_tol and 1 bin (object / placement moved)
    px_error_mean: float         # mean distance of the moved argmax from g . (old argmax), action px
    bin_exact: float             # fraction of trials with exactly the expected bin
    pick_side_success: float     # place only (nan for pick): picked object rotated, bin shifts by -angle
    absolute_px_error: float     # mean distance of the argmax from the true object/slot position
    absolute_bin_within1: float  # fraction of trials whose argmax bin is within 1 of the true angle
    angular_contrast: float      # median (max - min over bins at argmax) / (map max - map min)
    n_trials: int

    def passed(self, c4_tol: float = 1e-4, arbitrary_tol: float = 0.05, min_success: float = 0.9) -> bool:
        """The kit's pass thresholds (``tests/test_equivariance.py``, notebook 04)."""
        ok = (self.c4_error < c4_tol and self.arbitrary_error < arbitrary_tol and self.success >= min_success
              and self.absolute_bin_within1 >= min_success and self.absolute_px_error < 1.5
              and self.angular_contrast > 0.1)
        return ok and (self.module == "pick" or self.pick_side_success >= min_success)


def relative_error(actual: torch.Tensor, expected: torch.Tensor, mask: torch.Tensor | None = None) -> float:
    """||actual - expected|| / ||expected||, optionally inside a mask."""
    diff, ref = actual - expected, expected
    if mask is not None:
        diff, ref = diff * mask, ref * mask
    return float(diff.norm() / ref.norm().clamp_min(1e-30))


def c4_error(head, features: torch.Tensor, n: int, pick_side: bool = False) -> float:
    """Max over quarter turns q of the error of head(rot90(f, q)) vs roll(rot90(head(f), q), q n/4).

    ``pick_side``: f is the place module's query map, turned about the pick cell; the place map
    then keeps its pixels and rolls by -q n/4 (Eq. 5 with g1 = identity).
    """
    base = head(features)
    expect = (lambda q: torch.roll(base, -q * n // 4, 1)) if pick_side else (
        lambda q: torch.roll(rot90(base, q), q * n // 4, 1))
    errors = [relative_error(head(rot90(features, q)), expect(q)) for q in (1, 2, 3)]
    return max(errors)


def fine(cell, stride: int):
    """Feature-cell coordinate -> action-grid coordinate of the same point (cell centres)."""
    return (np.asarray(cell, float) + 0.5) * stride - 0.5


def moved_map(logits: torch.Tensor, bins: int, phi: float, pivot, shift) -> torch.Tensor:
    """The map of the moved scene predicted from the old one: A'[i, p] = A[i - bins, g^-1 p].

    ``pivot`` and ``shift`` are in action-grid pixels (x, y) = (col, row); bicubic resampling.
    """
    B, n, H, W = logits.shape
    y, x = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64), indexing="ij")
    p = torch.stack([x - pivot[0] - shift[0], y - pivot[1] - shift[1]], -1)  # (H, W, 2)
    rinv = torch.from_numpy(scenes.rotation_matrix(-phi))
    src = p @ rinv.T + torch.tensor(pivot, dtype=torch.float64)  # g^-1 p
    grid = torch.stack([2 * src[..., 0] / (W - 1) - 1, 2 * src[..., 1] / (H - 1) - 1], -1)
    rolled = torch.roll(logits, bins, 1)
    return F.grid_sample(rolled, grid[None].expand(B, -1, -1, -1).to(logits), mode="bicubic", align_corners=True)


def interior(shape, margin: float, phi: float, pivot, shift) -> torch.Tensor:
    """(H, W) mask of pixels p with p and g^-1 p at least ``margin`` inside the map."""
    H, W = shape
    y, x = np.mgrid[0:H, 0:W].astype(float)
    back = (np.stack([x - pivot[0] - shift[0], y - pivot[1] - shift[1]], -1) @ scenes.rotation_matrix(-phi).T
            + np.asarray(pivot))
    inside = lambda px, py: (px >= margin) & (px <= W - 1 - margin) & (py >= margin) & (py <= H - 1 - margin)
    return torch.from_numpy(inside(x, y) & inside(back[..., 0], back[..., 1])).float()


def arbitrary_error(head, rng, channels: int, size: int, stride: int, k: int, phi: float, bins: int, shift) -> float:
    """Whole-map error for a smooth analytic background scene moved by (phi, shift)."""
    background = scenes.random_blobs(rng, 30, channels, (size, size), (1.5, 3.5), 1.0)
    c = ((size - 1) / 2,) * 2
    before = scenes.render(background, (size, size))[None]
    after = scenes.render(scenes.transform(background, phi, c, shift), (size, size))[None]
    A0, A1 = head(before), head(after)
    pivot, t = tuple(fine(c, stride)), tuple(np.asarray(shift) * stride)
    mask = interior(A0.shape[-2:], (k // 2 + 2) * stride, phi, pivot, t)
    return relative_error(A1, moved_map(A0, bins, phi, pivot, t), mask)


def angle_setup(n: int, angle_deg: float):
    """Snap the test angle to a whole number of bins (so the angle axis is an exact roll)."""
    bins = max(1, round(angle_deg / (360 / n)))
    return bins, 2 * math.pi * bins / n


def compare(A, expected_px, expected_bin, n, px_tol):
    """Per-trial (px error, bin error) of argmax(A) vs expectations; A is (T, n, H, W)."""
    u, v, i = decode_action(A)
    u, v, i = u.cpu().numpy(), v.cpu().numpy(), i.cpu().numpy()
    px = np.hypot(v - expected_px[:, 0], u - expected_px[:, 1])
    db = (i - expected_bin) % n
    db = np.minimum(db, n - db)
    return px, db, (px <= px_tol) & (db <= 1)


def contrast(A: torch.Tensor) -> float:
    u, v, _ = decode_action(A)
    at = A[torch.arange(len(u)), :, u, v]  # (T, n) profile over bins at the argmax pixel
    span = (A.flatten(1).max(1).values - A.flatten(1).min(1).values).clamp_min(1e-30)
    return float(((at.max(1).values - at.min(1).values) / span).median())


def trial_poses(rng, count: int, size: int, margin: float):
    """(count, 3) random (x, y, theta), x and y at least ``margin`` cells from the border."""
    xy = rng.uniform(margin, size - 1 - margin, size=(count, 2))
    return np.concatenate([xy, rng.uniform(0, 2 * math.pi, (count, 1))], 1)


def distractor(rng, obj, centre, size: int, margin: float, min_dist: float):
    """The mirrored twin of ``obj`` at a random spot at least ``min_dist`` from ``centre``."""
    for _ in range(200):
        x, y = rng.uniform(margin, size - 1 - margin, 2)
        if math.hypot(x - centre[0], y - centre[1]) >= min_dist:
            return scenes.posed(scenes.mirror(obj, (0.0, 0.0)), x, y, rng.uniform(0, 2 * math.pi))
    raise ValueError(f"size {size} is too small to hold an object and its distractor; use a larger size")


def _setup(model, seed):
    """Seeded generators, and the model's device: inputs go there, maps come back to the CPU."""
    torch.manual_seed(seed)
    device = next(model.parameters()).device
    return np.random.default_rng(seed), model.config.map_stride, model.config.n_rotations, device


@torch.no_grad()
def check_pick_equivariance(model: PickModule, text: torch.Tensor | None = None, *, size: int = 48,
                            n_trials: int = 20, angle_deg: float = 30.0, shift=(5.0, -3.0),
                            px_tol: float = 1.5, seed: int = 0) -> EquivarianceReport:
    """Measure Eq. 4 on the pick head. ``size``: feature-grid side; ``shift`` in feature cells."""
    rng, s, n, dev = _setup(model, seed)
    c, k = model.config, model.config.kernel_size
    C, r = c.feature_channels, (k - 1) / 2
    bins, phi = angle_setup(n, angle_deg)
    if text is None:
        text = F.normalize(torch.randn(1, c.text_dim), dim=-1)
    own = model.kernel(text.to(dev))  # the model's own kappa(l), for the whole-map errors
    head = lambda f: model.correlate(f.to(dev), own.expand(len(f), -1, -1, -1, -1)).cpu()
    c4 = c4_error(head, torch.randn(1, C, size, size), n)
    arb = arbitrary_error(head, rng, C, size, s, k, phi, bins, shift)

    obj = scenes.chiral_object(rng, C, 0.6 * r)
    template = scenes.render(scenes.posed(obj, r, r, 0.0), (k, k))[None]  # the object at bin 0
    stack = model.kappa.steer(template.to(dev))  # the model's own steering (mask, interpolation, switches)
    obj_head = lambda f: model.correlate(f.to(dev), stack.expand(len(f), -1, -1, -1, -1)).cpu()
    margin = r + max(abs(shift[0]), abs(shift[1])) + 2
    poses = trial_poses(rng, n_trials, size, margin)
    before, after = [], []
    for x, y, theta in poses:
        rest = (scenes.random_blobs(rng, 25, C, (size, size), (1.2, 3.0), 0.4)
                + distractor(rng, obj, (x, y), size, r + 1, 2.5 * r + 2))
        before.append(scenes.render(rest + scenes.posed(obj, x, y, theta), (size, size)))
        after.append(scenes.render(rest + scenes.posed(obj, x + shift[0], y + shift[1], theta + phi), (size, size)))
    A0, A1 = obj_head(torch.stack(before)), obj_head(torch.stack(after))
    true_px = fine(poses[:, :2], s)
    true_bin = np.round(poses[:, 2] / (2 * math.pi / n)).astype(int) % n
    abs_px, abs_db, _ = compare(A0, true_px, true_bin, n, px_tol)
    u0, v0, i0 = decode_action(A0)
    old = np.stack([v0.cpu().numpy(), u0.cpu().numpy()], 1).astype(float)  # (col, row) of the old argmax
    expected = (old - true_px) @ scenes.rotation_matrix(phi).T + true_px + np.asarray(shift) * s
    px, db, ok = compare(A1, expected, (i0.cpu().numpy() + bins) % n, n, px_tol)
    return EquivarianceReport("pick", c4, arb, math.degrees(phi), float(ok.mean()), float(px.mean()),
                              float((db == 0).mean()), float("nan"), float(abs_px.mean()),
                              float((abs_db <= 1).mean()), contrast(A0), n_trials)


@torch.no_grad()
def check_place_equivariance(model: PlaceModule, *, size: int = 49, n_trials: int = 20, angle_deg: float = 30.0,
                             shift=(5.0, -3.0), px_tol: float = 1.5, seed: int = 0) -> EquivarianceReport:
    """Measure Eq. 5 on the place head (key map, crop-and-rotate kernel, correlation)."""
    rng, s, n, dev = _setup(model, seed)
    c, k = model.config, model.config.crop_size
    C, r = c.feature_channels, (k - 1) / 2
    bins, phi = angle_setup(n, angle_deg)
    if size % 2 == 0:
        raise ValueError(f"size must be odd for the place check (the C4 pivot is the centre cell), got {size}")
    centre_uv = torch.full((1, 2), (size - 1) // 2 * s, device=dev)  # action pixel in the centre cell
    key, query = torch.randn(1, C, size, size, device=dev), torch.randn(1, C, size, size, device=dev)
    crops = lambda q, uv: model.kernel_from_query(q.to(dev), uv.to(dev))
    kernels = crops(query, centre_uv)
    place_side = c4_error(lambda f: model.correlate(f, kernels), key, n)
    pick_side = c4_error(lambda q: model.correlate(key, crops(q, centre_uv)), query, n, pick_side=True)
    # Whole-map error with a smooth query (a white-noise crop is as rough as a kernel gets, 3.3).
    smooth = scenes.render(scenes.random_blobs(rng, 30, C, (size, size), (1.5, 3.5), 1.0), (size, size))[None]
    smooth_kernels = crops(smooth, centre_uv)
    head = lambda f: model.correlate(f.to(dev), smooth_kernels.expand(len(f), -1, -1, -1, -1)).cpu()
    arb = arbitrary_error(head, rng, C, size, s, k, phi, bins, shift)

    obj = scenes.chiral_object(rng, C, 0.6 * r)
    margin = r + max(abs(shift[0]), abs(shift[1])) + 2
    slots, picks = trial_poses(rng, n_trials, size, margin), trial_poses(rng, n_trials, size, r + 1)
    picks[:, :2] = np.round(picks[:, :2])  # the pick pivot is a feature cell
    pick_uv = torch.from_numpy(picks[:, [1, 0]] * s).long()  # (row, col) action pixels in those cells
    keys, keys_moved, queries, queries_turned = [], [], [], []
    for (x, y, theta), (px_, py_, theta_p) in zip(slots, picks):
        bg_key = scenes.random_blobs(rng, 25, C, (size, size), (1.2, 3.0), 0.4)
        bg_query = scenes.random_blobs(rng, 25, C, (size, size), (1.2, 3.0), 0.4)
        keys.append(scenes.render(bg_key + scenes.posed(obj, x, y, theta), (size, size)))
        keys_moved.append(scenes.render(bg_key + scenes.posed(obj, x + shift[0], y + shift[1], theta + phi),
                                        (size, size)))
        queries.append(scenes.render(bg_query + scenes.posed(obj, px_, py_, theta_p), (size, size)))
        queries_turned.append(scenes.render(bg_query + scenes.posed(obj, px_, py_, theta_p + phi), (size, size)))
    K0, K1 = torch.stack(keys).to(dev), torch.stack(keys_moved).to(dev)
    k0, k1 = crops(torch.stack(queries), pick_uv), crops(torch.stack(queries_turned), pick_uv)
    A0, A_placed, A_turned = (model.correlate(K, kern).cpu() for K, kern in ((K0, k0), (K1, k0), (K0, k1)))
    true_px = fine(slots[:, :2], s)
    true_bin = np.round((slots[:, 2] - picks[:, 2]) / (2 * math.pi / n)).astype(int) % n  # delta = yaw_q - yaw_p
    abs_px, abs_db, _ = compare(A0, true_px, true_bin, n, px_tol)
    u0, v0, i0 = decode_action(A0)
    old = np.stack([v0.cpu().numpy(), u0.cpu().numpy()], 1).astype(float)
    expected = (old - true_px) @ scenes.rotation_matrix(phi).T + true_px + np.asarray(shift) * s
    px, db, ok = compare(A_placed, expected, (i0.cpu().numpy() + bins) % n, n, px_tol)
    _, _, ok_pick = compare(A_turned, old, (i0.cpu().numpy() - bins) % n, n, px_tol)
    return EquivarianceReport("place", max(place_side, pick_side), arb, math.degrees(phi), float(ok.mean()),
                              float(px.mean()), float((db == 0).mean()), float(ok_pick.mean()),
                              float(abs_px.mean()), float((abs_db <= 1).mean()), contrast(A0), n_trials)


def check_equivariance(model, text: torch.Tensor | None = None, **kwargs) -> EquivarianceReport:
    """``check_pick_equivariance`` or ``check_place_equivariance``, by the model's type."""
    if isinstance(model, PickModule):
        return check_pick_equivariance(model, text, **kwargs)
    if isinstance(model, PlaceModule):
        return check_place_equivariance(model, **kwargs)
    raise TypeError(f"check_equivariance takes a PickModule or PlaceModule, got {type(model).__name__}; the "
                    "baselines rotate their inputs, not a kernel, and have no exact head to check")


# -- measurements and mutation controls of notebook 04 ------------------------------------------
@torch.no_grad()
def track_argmax(stack: torch.Tensor, obj: scenes.Blobs, poses: Sequence[tuple[float, float, float]],
                 shape: tuple[int, int], background: scenes.Blobs | None = None) -> np.ndarray:
    """Render ``obj`` at each pose (x, y, theta) on ``background``, correlate with the kernel stack,
    and return the argmax of each map: (P, 3) int array of (row u, column v, bin i).

    stack: (1, n, C, k, k) from ``rotation_stack``. Coordinates as everywhere in the kit:
    x = column, y = row, theta counter-clockwise in (col, row); bin i is the yaw 2 pi i / n.
    """
    images = []
    for x, y, theta in poses:
        blobs = scenes.posed(obj, x, y, theta)
        images.append(scenes.render(blobs if background is None else background + blobs, shape))
    maps = correlate(torch.stack(images), stack.expand(len(images), -1, -1, -1, -1))  # (P, n, H, W)
    u, v, i = decode_action(maps)
    return np.stack([u.numpy(), v.numpy(), i.numpy()], 1)


class AngleOffsetKernel(SteerableKernel):
    """A deliberately wrong kappa: the correct stack rolled by ``bins`` along the angle axis.

    Every bin still holds an exact rotation of psi(l) one step apart, so every *relative*
    equivariance measure passes; the reported angle is off by the constant 2 pi bins / n, which
    only an absolute test (known pose -> known argmax) sees.
    """

    def __init__(self, inner: SteerableKernel, bins: int):
        torch.nn.Module.__init__(self)
        self.n_rotations, self.rotate, self.interpolation = inner.n_rotations, inner.rotate, inner.interpolation
        self.psi, self.bins = inner.psi, int(bins)

    def steer(self, base: torch.Tensor) -> torch.Tensor:
        return torch.roll(super().steer(base), self.bins, 1)


def with_angle_offset(model: PickModule, bins: int) -> PickModule:
    """A copy of ``model`` whose kernel stack is rolled by ``bins`` (the mutation control)."""
    mutant = copy.deepcopy(model)
    mutant.kappa = AngleOffsetKernel(mutant.kappa, bins)
    return mutant


def small_pick_config(n_rotations: int = 24, kernel_size: int = 15, map_stride: int = 1, **kw) -> PickConfig:
    """The head configuration the equivariance checks use (notebook 04, tests): full resolution
    (map_stride 1), a 15-cell kernel, 15 degree bins, a small UNet (the check feeds features
    straight to the head)."""
    return PickConfig(n_rotations=n_rotations, kernel_size=kernel_size, map_stride=map_stride, unet_widths=(8, 8), **kw)


def small_place_config(n_rotations: int = 24, crop_size: int = 15, map_stride: int = 1, **kw) -> PlaceConfig:
    """The place-module counterpart of ``small_pick_config``."""
    return PlaceConfig(n_rotations=n_rotations, crop_size=crop_size, map_stride=map_stride, unet_widths=(8, 8), **kw)
