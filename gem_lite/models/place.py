"""f_place, GEM's place module (Sec. III-B): key features correlated with a rotated crop at the pick.

    key   = UNet_key(rgbd, text) * R^place                   (B, C, h, w)
    query = UNet_query(rgbd, text)                           (B, C, h, w), the second feature map
    kernel= crop of query around the pick pixel, rotated n times   (B, n, C, k, k)
    logits[b, i, p] = sum_x <key[b](p + x), kernel[b, i](x)>  (B, n, h, w), ``logits``: the training map
    forward = logits upsampled to (B, n, H, W)                for inference

argmax gives (u, v, delta theta): the place pixel and the *relative* yaw delta = 2 pi i / n applied
to the held object (place yaw = pick yaw + delta, ``gem_lite.models.actions``).

Bi-equivariance (Eq. 5): moving the placement by g1 moves the place pixel by g1 and adds theta(g1)
to delta; rotating the picked object by g2 subtracts theta(g2) from delta (the kernel stack rolls
by +theta(g2), so the matching bin moves by -theta(g2)). Exact for 90 degrees, approximate else.

Crop: a crop larger than k (about k sqrt 2) is rotated and then centre-cropped to k, so the
corners of every rotated kernel hold real neighbourhood content, then the soft disk mask.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..config import ConfigBase
from . import rotation
from .ablations import Ablation
from .core import check_inputs, feature_pixel, gate_by_relevancy, to_action_grid
from .rotation import check_kernel_size, check_n_rotations, soft_disk_mask
from .unet import UNet


@dataclass(frozen=True)
class PlaceConfig(ConfigBase):
    text_dim: int = 128
    """D of the CLIP sentence embedding (128 bundled tiny model, 512 ViT-B-32, 1024 RN50)."""
    n_rotations: int = 16
    """n, bins of delta theta (paper: 72). 16 (22.5 deg) for CPU, as the pick module."""
    crop_size: int = 11
    """k of the place kernel in feature cells (odd). 11 cells at stride 2 = 22 px = 6.9 cm, covers
    a 4 cm block with a margin; Transporter uses 64 px at full resolution. Cost grows with k^2."""
    feature_channels: int = 4
    """C of the key and query features. The place correlation is the costliest op, linear in C."""
    unet_widths: tuple[int, ...] = (8, 16, 32)
    """Channels per level of both UNets, finest first."""
    text_channels: int = 16
    """Width of the projected text at each UNet bottleneck."""
    map_stride: int = 2
    """Features and correlation at 1/s resolution, logits upsampled back (see PickConfig)."""
    interpolation: str = "bicubic"
    """grid_sample mode for off-axis bins of the crop."""
    correlation: str = "auto"
    """"conv2d", "fft" or "auto" (FFT from k = 17)."""
    ablation: Ablation = field(default_factory=Ablation)
    """Table III switches; this module reads no_relevancy (the kernel switches are pick-only)."""


def crop_rotation_stack(query: torch.Tensor, centres: torch.Tensor, k: int, n: int,
                        mode: str = "bicubic") -> torch.Tensor:
    """Rotated crops of ``query`` around each sample's pivot cell.

    | Symbol  | Shape           | Description                                          |
    |---------|-----------------|------------------------------------------------------|
    | query   | (B, C, h, w)    | query feature map                                     |
    | centres | (B, 2) int      | pivot cells (row, col) on the feature grid            |
    | return  | (B, n, C, k, k) | bin i = the neighbourhood of the pivot rotated by 2 pi i / n |
    """
    B, C, h, w = query.shape
    check_kernel_size(k)
    if centres.shape != (B, 2) or (centres < 0).any() or (centres[:, 0] >= h).any() or (centres[:, 1] >= w).any():
        raise ValueError(f"centres must be (B={B}, 2) feature cells inside {(h, w)}, got {centres.tolist()}")
    extra = math.ceil((math.sqrt(2) - 1) / 2 * k) + 2  # corners of the k window stay inside the big disk
    big = k + 2 * extra
    padded = F.pad(query, (big // 2,) * 4)  # zeros beyond the workspace
    crops = torch.stack([padded[b, :, u:u + big, v:v + big] for b, (u, v) in enumerate(centres.tolist())])
    stack = rotation.rotation_stack(crops, n, mode=mode)  # (B, n, C, big, big)
    stack = stack[..., extra:extra + k, extra:extra + k]  # (B, n, C, k, k)
    return stack * soft_disk_mask(k, device=query.device, dtype=query.dtype)


class PlaceModule(nn.Module):
    """f_place(o, l, R^place, pick pixel) -> (B, n, H, W) place logits."""

    def __init__(self, config: PlaceConfig | None = None):
        super().__init__()
        self.config = c = config or PlaceConfig()
        check_kernel_size(c.crop_size)
        check_n_rotations(c.n_rotations)
        make = lambda: UNet(4, c.feature_channels, c.unet_widths, c.text_dim, c.text_channels, c.map_stride)
        self.key_net, self.query_net = make(), make()

    def features(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None) -> torch.Tensor:
        """Key features UNet_key(o, l) * R^place.

        | Symbol    | Shape             | Description                   |
        |-----------|-------------------|-------------------------------|
        | rgbd      | (B, 4, H, W)      | top-down RGB-D                |
        | text      | (B, D)            | place sentence embedding      |
        | relevancy | (B, H, W) or None | R^place                       |
        | return    | (B, C, H/s, W/s)  | key features                  |
        """
        c = self.config
        check_inputs(rgbd, text, relevancy, c.text_dim, self.key_net.downsampling)
        key = self.key_net(rgbd, text)  # (B, C, H/s, W/s)
        return gate_by_relevancy(key, relevancy, c.map_stride, c.ablation.multiplies_relevancy, "R^place")

    def kernel(self, rgbd: torch.Tensor, text: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """(B, n, C, k, k) rotated crops of UNet_query(o, l) around the pick pixels (B, 2) (row, col).

        The pick pixel is on the action grid; the crop is centred on the feature cell holding it
        (so at map_stride 2 the pivot is up to one action pixel off).
        """
        check_inputs(rgbd, text, None, self.config.text_dim, self.query_net.downsampling)
        return self.kernel_from_query(self.query_net(rgbd, text), pick_uv)

    def kernel_from_query(self, query: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """The crop-and-rotate half of ``kernel`` on a given (B, C, h, w) query map (for checks)."""
        c = self.config
        return crop_rotation_stack(query, feature_pixel(pick_uv.long(), c.map_stride), c.crop_size,
                                   c.n_rotations, c.interpolation)

    def correlate(self, features: torch.Tensor, kernels: torch.Tensor, upsample: bool = True) -> torch.Tensor:
        """(B, C, h, w) key, (B, n, C, k, k) crops -> (B, n, s h, s w) place logits; (B, n, h, w) if not upsample."""
        logits = rotation.correlate(features, kernels, self.config.correlation)  # Eq. 5: crop stack * key
        return to_action_grid(logits, self.config.map_stride) if upsample else logits

    def logits(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None,
               pick_uv: torch.Tensor) -> torch.Tensor:
        """Native-resolution place logits, for training with ``action_map_loss``.

        | Symbol    | Shape             | Description                                   |
        |-----------|-------------------|-----------------------------------------------|
        | rgbd      | (B, 4, H, W)      | top-down RGB-D                                |
        | text      | (B, D)            | l_place sentence embedding                    |
        | relevancy | (B, H, W) or None | R^place                                       |
        | pick_uv   | (B, 2) int        | pick pixel (row u, col v), full action grid   |
        | return    | (B, n, H/s, W/s)  | logits on the feature grid (``core.feature_pixel``) |
        """
        key, kernels = self.features(rgbd, text, relevancy), self.kernel(rgbd, text, pick_uv)
        return self.correlate(key, kernels, upsample=False)

    def forward(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None,
                pick_uv: torch.Tensor) -> torch.Tensor:
        """Place logits upsampled to the action grid, for inference.

        | Symbol    | Shape             | Description                             |
        |-----------|-------------------|-----------------------------------------|
        | rgbd      | (B, 4, H, W)      | top-down RGB-D                          |
        | text      | (B, D)            | l_place sentence embedding              |
        | relevancy | (B, H, W) or None | R^place                                 |
        | pick_uv   | (B, 2) int        | pick pixel (row u, col v), action grid  |
        | return    | (B, n, H, W)      | place logits over (delta bin, row, col) |
        """
        return to_action_grid(self.logits(rgbd, text, relevancy, pick_uv), self.config.map_stride)
