"""Action maps <-> actions <-> world poses, with the conventions of ``gem_lite.perception.geometry``.

A map is (B, n, H, W) (or (n, H, W)): cell (i, u, v) = rotation bin i, row u (world y), column v
(world x). Pick: yaw = bin yaw. Place: the bin is delta = yaw_place - yaw_pick, so
yaw_place = yaw_pick + bin yaw. No sign flips; the round trip pose -> cell -> pose is tested.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from gem_lite.perception.action import Action, Pose
from gem_lite.perception.geometry import DEFAULT_GRID, Grid, bin_to_yaw, wrap_angle, yaw_to_bin

from .core import feature_pixel


def decode_action(logits: torch.Tensor):
    """argmax over the whole map -> (u, v, bin): the a* = argmax f of Eq. 4 (pick) and Eq. 5 (place).

    | Symbol | Shape                        | Description                         |
    |--------|------------------------------|-------------------------------------|
    | logits | (B, n, H, W) or (n, H, W)    | action map                          |
    | return | three (B,) long tensors, or three ints for an (n, H, W) map: row u, column v, bin |
    """
    if logits.dim() not in (3, 4):
        raise ValueError(f"logits must be (B, n, H, W) or (n, H, W), got {tuple(logits.shape)}")
    batched = logits if logits.dim() == 4 else logits[None]
    B, n, H, W = batched.shape
    flat = batched.reshape(B, -1).argmax(1)  # index into the flattened (n, H, W) map
    i, rem = flat // (H * W), flat % (H * W)
    u, v = rem // W, rem % W
    if logits.dim() == 3:
        return int(u), int(v), int(i)
    return u, v, i


def action_index(u, v, i, n: int, shape: tuple[int, int]):
    """(u, v, bin) -> index into the flattened (n * H * W) map: the cross-entropy target."""
    H, W = shape
    return (i % n) * H * W + u * W + v


def action_map_loss(logits: torch.Tensor, target_uv: torch.Tensor, target_bin: torch.Tensor,
                    stride: int) -> torch.Tensor:
    """Cross-entropy over the whole native-resolution action map (training loss of Eq. 4 and Eq. 5).

    | Symbol     | Shape        | Description                                                  |
    |------------|--------------|--------------------------------------------------------------|
    | logits     | (B, n, h, w) | native logits, ``module.logits(...)``; h = H / s, w = W / s    |
    | target_uv  | (B, 2)       | int demonstrated pixel (row u, col v) at full resolution (H, W) |
    | target_bin | (B,)         | int demonstrated bin in [0, n) (pick yaw bin, or place delta bin) |
    | stride     | int          | s, the module's ``config.map_stride``                          |
    | return     | ()           | mean over the batch of -log softmax(logits[b].flatten())[target] |

    Labels are binned with ``core.feature_pixel`` (its docstring gives the pixel mapping). Training
    on the native map instead of the upsampled one skips the upsampling and an s^2 times larger
    softmax; inference keeps ``forward`` (upsampled) for the sub-cell argmax.

    Denormals: when the maps sharpen, the softmax tails underflow to denormal floats and the
    correlation backward became 30-40x slower (measured on random large logits: 0.25 s -> 9 s per
    correlation at batch 8). ``torch.set_flush_denormal(True)`` (the trainer calls it) only sets the
    calling thread's flag, not torch's worker threads: with 2 threads a step still slowed from 0.6
    to 1.5 s. So the gradient that enters the network is flushed here: entries below
    ``TINY_GRADIENT`` (no effect on any update) become exact zeros.
    """
    if logits.dim() != 4:
        raise ValueError(f"logits must be (B, n, h, w) native maps, got {tuple(logits.shape)}")
    B, n, h, w = logits.shape
    if target_uv.shape != (B, 2) or target_bin.shape != (B,):
        raise ValueError(f"target_uv must be (B={B}, 2) and target_bin (B={B},), got "
                         f"{tuple(target_uv.shape)} and {tuple(target_bin.shape)}")
    cell = feature_pixel(target_uv.long(), stride)  # (B, 2) native cells on the (h, w) grid
    if (cell < 0).any() or (cell[:, 0] >= h).any() or (cell[:, 1] >= w).any():
        raise ValueError(f"target_uv {target_uv.tolist()} falls outside the {(h * stride, w * stride)} action grid "
                         f"of these (h, w) = {(h, w)} logits at stride {stride}; pass full-resolution pixels")
    target = action_index(cell[:, 0], cell[:, 1], target_bin.long(), n, (h, w))  # (B,) index into n*h*w
    if logits.requires_grad:
        logits.register_hook(flush_tiny)
    return F.cross_entropy(logits.reshape(B, -1), target)


TINY_GRADIENT = 1e-30
"""Gradient entries below this magnitude are set to 0 (float32 denormals start at 1.2e-38)."""


def flush_tiny(grad: torch.Tensor) -> torch.Tensor:
    """``grad`` with entries of magnitude below ``TINY_GRADIENT`` set to exactly 0."""
    return grad.masked_fill(grad.abs() < TINY_GRADIENT, 0.0)


def pick_pose(u: int, v: int, i: int, heightmap: np.ndarray, n: int, grid: Grid = DEFAULT_GRID):
    """Pick cell -> world ((3,) xyz, yaw): yaw is the bin yaw 2 pi i / n."""
    return grid.pix_to_xyz(int(u), int(v), heightmap), bin_to_yaw(i, n)


def place_pose(u: int, v: int, i: int, heightmap: np.ndarray, n: int, pick_yaw: float,
               grid: Grid = DEFAULT_GRID):
    """Place cell -> world ((3,) xyz, yaw) with yaw = pick_yaw + delta (bin yaw), wrapped to [0, 2 pi)."""
    return grid.pix_to_xyz(int(u), int(v), heightmap), float(wrap_angle(pick_yaw + bin_to_yaw(i, n)))


def pose_to_action(xyz, yaw: float, n: int, grid: Grid = DEFAULT_GRID, pick_yaw: float | None = None):
    """World pose -> (u, v, bin): the inverse of ``pick_pose`` (or ``place_pose`` given pick_yaw).

    For a place pose pass the pick yaw: the bin is that of delta = yaw - pick_yaw.
    """
    u, v = grid.xy_to_pix(xyz[0], xyz[1])
    angle = yaw if pick_yaw is None else yaw - pick_yaw
    return int(u), int(v), yaw_to_bin(angle, n)


def maps_to_action(pick_logits: torch.Tensor, place_logits: torch.Tensor, heightmap: np.ndarray,
                   grid: Grid = DEFAULT_GRID) -> Action:
    """(n, H, W) pick and place maps of one sample -> the simulator's ``Action`` (two tool poses).

    The place map's bins are delta = yaw_place - yaw_pick, so the place yaw adds the pick yaw;
    the simulator turns the held object by exactly ``place.yaw - pick.yaw``.
    """
    u, v, i = decode_action(pick_logits)
    pick_xyz, pick_yaw = pick_pose(u, v, i, heightmap, pick_logits.shape[0], grid)
    u, v, i = decode_action(place_logits)
    place_xyz, place_yaw = place_pose(u, v, i, heightmap, place_logits.shape[0], pick_yaw, grid)
    return Action(Pose(tuple(pick_xyz), pick_yaw), Pose(tuple(place_xyz), place_yaw))
