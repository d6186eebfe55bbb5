"""The Table I baselines, as siblings of ``PickModule`` / ``PlaceModule`` (same methods, same order).

Transporter-Lan (Zeng et al. 2020 with the text at the UNet bottleneck) and a CLIPort-style
two-stream model (Shridhar et al. 2021). Written from the papers' descriptions, at the same CPU
scale as GEM (map stride, widths, n) so that a comparison measures the method, not the budget.
Neither uses relevancy maps; neither has a steerable kernel, so neither guarantees Eq. 4: Transporter gets its pick angles by
rotating the input and its place angles by rotating the image crop *before* the query network.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..config import ConfigBase
from . import rotation
from .core import check_inputs, feature_pixel, to_action_grid
from .place import crop_rotation_stack
from .rotation import check_kernel_size, check_n_rotations, soft_disk_mask
from .unet import UNet, conv_block


@dataclass(frozen=True)
class BaselineConfig(ConfigBase):
    text_dim: int = 128
    """D of the CLIP sentence embedding (as PickConfig)."""
    clip_dim: int = 128
    """D_clip of the dense CLIP patch grid (CLIPort semantic stream); the joint space, = text_dim."""
    pick_rotations: int = 1
    """Pick bins. 1 as in the released Transporter and CLIPort agents (suction: no pick angle);
    Transporter-Lan accepts a multiple of 4 (n input rotations, n UNet passes)."""
    n_rotations: int = 16
    """n, place bins (Transporter uses 36; 16 here to match the GEM CPU default)."""
    crop_size: int = 11
    """Place kernel size k in feature cells (odd), as PlaceConfig.crop_size."""
    feature_channels: int = 4
    """C of the place key/query features (the pick map has one channel)."""
    unet_widths: tuple[int, ...] = (8, 16, 32)
    """UNet channels per level, as GEM's."""
    text_channels: int = 16
    """Projected text width at the bottleneck."""
    map_stride: int = 2
    """Feature resolution 1/s, as GEM's."""
    correlation: str = "auto"
    """Place correlation method, as GEM's."""


def rotate_images(x: torch.Tensor, angle: float) -> torch.Tensor:
    """(B, C, H, W) rotated by ``angle`` about the image centre (kit convention), bilinear, zero fill."""
    B, C, H, W = x.shape
    c, s = math.cos(angle), math.sin(angle)
    # affine_grid works in normalised coords; (W-1)/(H-1) ratios make it a rotation in pixels.
    ax, ay = (W - 1) / 2, (H - 1) / 2
    theta = torch.tensor([[c, s * ay / ax, 0.0], [-s * ax / ay, c, 0.0]], dtype=x.dtype, device=x.device)
    grid = F.affine_grid(theta[None].expand(B, -1, -1), [B, C, H, W], align_corners=True)
    return F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=True)


class TransporterLanPick(nn.Module):
    """Transporter-Lan attention: UNet(o, l) logits, pick angles from rotated inputs.

    Differs from GEM in: no relevancy map, no kernel; the UNet output itself is the pick map, and
    each of the ``pick_rotations`` angles is one more UNet pass on a rotated input.
    """

    def __init__(self, config: BaselineConfig | None = None):
        super().__init__()
        self.config = c = config or BaselineConfig()
        if c.pick_rotations != 1:
            check_n_rotations(c.pick_rotations)
        self.unet = UNet(4, 1, c.unet_widths, c.text_dim, c.text_channels, c.map_stride)

    def features(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 4, H, W), (B, D) -> (B, n_pick, H/s, W/s): UNet logits per input rotation.

        Bin i is the map of the input rotated by -theta_i, rotated back by +theta_i (the scene
        seen as if the tool had yaw theta_i). ``relevancy`` is accepted and ignored.
        """
        c = self.config
        check_inputs(rgbd, text, None, c.text_dim, self.unet.downsampling)
        maps = []
        for i in range(c.pick_rotations):
            theta = 2 * math.pi * i / c.pick_rotations
            out = self.unet(rotate_images(rgbd, -theta) if i else rgbd, text)
            maps.append(rotate_images(out, theta) if i else out)
        return torch.cat(maps, 1)

    def kernel(self, text: torch.Tensor) -> None:
        """Transporter's attention has no kernel."""
        return None

    def correlate(self, features: torch.Tensor, kernels: None = None, upsample: bool = True) -> torch.Tensor:
        """No correlation: the features are the logits; upsampled to (B, n_pick, H, W) unless not upsample."""
        return to_action_grid(features, self.config.map_stride) if upsample else features

    def logits(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None = None) -> torch.Tensor:
        """(B, n_pick, H/s, W/s) native logits, for ``action_map_loss`` (as GEM's)."""
        return self.correlate(self.features(rgbd, text), self.kernel(text), upsample=False)

    def forward(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None = None) -> torch.Tensor:
        return to_action_grid(self.logits(rgbd, text), self.config.map_stride)


class TransporterLanPlace(nn.Module):
    """Transporter-Lan transport: key UNet(o, l) correlated with query-UNet outputs of rotated crops.

    Differs from GEM in: no relevancy map; the RGB-D crop around the pick is rotated n times and the
    query UNet runs on each of the n crops (crop before network, n query passes), instead of
    rotating one crop of query features.
    """

    def __init__(self, config: BaselineConfig | None = None):
        super().__init__()
        self.config = c = config or BaselineConfig()
        check_kernel_size(c.crop_size)
        check_n_rotations(c.n_rotations)
        make = lambda: UNet(4, c.feature_channels, c.unet_widths, c.text_dim, c.text_channels, c.map_stride)
        self.key_net, self.query_net = make(), make()

    def features(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None = None) -> torch.Tensor:
        """(B, C, H/s, W/s) key features; ``relevancy`` is accepted and ignored."""
        check_inputs(rgbd, text, None, self.config.text_dim, self.key_net.downsampling)
        return self.key_net(rgbd, text)

    def kernel(self, rgbd: torch.Tensor, text: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """(B, n, C, k, k): the query UNet on n rotated RGB-D crops around the pick pixels (B, 2)."""
        c = self.config
        B, n, s = rgbd.shape[0], c.n_rotations, c.map_stride
        crop_px = s * c.crop_size - (s - 1)  # odd, and the stride-s stem maps it to k cells
        crops = crop_rotation_stack(rgbd, pick_uv.long(), crop_px, n)  # (B, n, 4, crop_px, crop_px)
        q = self.query_net(crops.flatten(0, 1), text.repeat_interleave(n, 0))  # (B*n, C, k, k)
        q = q.view(B, n, c.feature_channels, c.crop_size, c.crop_size)
        return q * soft_disk_mask(c.crop_size, device=q.device, dtype=q.dtype)

    def correlate(self, features: torch.Tensor, kernels: torch.Tensor, upsample: bool = True) -> torch.Tensor:
        """As GEM's: (B, C, h, w) key and (B, n, C, k, k) kernels -> (B, n, H, W), or (B, n, h, w) native."""
        logits = rotation.correlate(features, kernels, self.config.correlation)
        return to_action_grid(logits, self.config.map_stride) if upsample else logits

    def logits(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None,
               pick_uv: torch.Tensor) -> torch.Tensor:
        """(B, n, H/s, W/s) native logits, for ``action_map_loss`` (as GEM's)."""
        return self.correlate(self.features(rgbd, text), self.kernel(rgbd, text, pick_uv), upsample=False)

    def forward(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None,
                pick_uv: torch.Tensor) -> torch.Tensor:
        return to_action_grid(self.logits(rgbd, text, relevancy, pick_uv), self.config.map_stride)


class TwoStream(nn.Module):
    """CLIPort-style two-stream encoder: spatial UNet on RGB-D + semantic stream on CLIP patches.

    Semantic stream: the dense CLIP grid (B, D_clip, m, n) is projected by a 1x1 convolution,
    modulated element-wise by the projected sentence embedding (CLIPort's language fusion),
    upsampled to the feature grid and refined by a conv block. The streams are summed.
    """

    def __init__(self, c: BaselineConfig, out_channels: int):
        super().__init__()
        width = c.unet_widths[0]
        self.spatial = UNet(4, out_channels, c.unet_widths, 0, 0, c.map_stride)
        self.clip_proj = nn.Conv2d(c.clip_dim, width, 1)
        self.text_proj = nn.Linear(c.text_dim, width)
        self.refine = nn.Sequential(conv_block(width, width), nn.Conv2d(width, out_channels, 1))

    def forward(self, rgbd: torch.Tensor, text: torch.Tensor, clip_grid: torch.Tensor) -> torch.Tensor:
        spatial = self.spatial(rgbd)  # (B, C, h, w)
        sem = self.clip_proj(clip_grid) * self.text_proj(text)[:, :, None, None]  # (B, w, m, n)
        sem = F.interpolate(sem, size=spatial.shape[-2:], mode="bilinear", align_corners=False)
        return spatial + self.refine(sem)


def check_clip_grid(clip_grid: torch.Tensor, batch: int, clip_dim: int) -> None:
    if clip_grid.dim() != 4 or clip_grid.shape[:2] != (batch, clip_dim):
        raise ValueError(f"clip_grid must be (B={batch}, D_clip={clip_dim}, m, n) dense CLIP patch features "
                         f"(from the relevancy code), got {tuple(clip_grid.shape)}")


class CLIPortPick(nn.Module):
    """CLIPort attention: the two-stream map is the pick map (one bin, as the released agent).

    Differs from GEM in: no relevancy map and no kernel; CLIP enters as dense patch features fused
    into a second stream (not as a relevancy map); a single pick angle.
    """

    def __init__(self, config: BaselineConfig | None = None):
        super().__init__()
        self.config = c = config or BaselineConfig()
        if c.pick_rotations != 1:
            raise ValueError("CLIPortPick has one pick bin (pick_rotations=1); rotated CLIP grids are not supported")
        self.net = TwoStream(c, 1)

    def features(self, rgbd: torch.Tensor, text: torch.Tensor, clip_grid: torch.Tensor) -> torch.Tensor:
        """(B, 4, H, W), (B, D), (B, D_clip, m, n) -> (B, 1, H/s, W/s) pick logits."""
        check_inputs(rgbd, text, None, self.config.text_dim, self.net.spatial.downsampling)
        check_clip_grid(clip_grid, rgbd.shape[0], self.config.clip_dim)
        return self.net(rgbd, text, clip_grid)

    def kernel(self, text: torch.Tensor) -> None:
        """CLIPort's attention has no kernel."""
        return None

    def correlate(self, features: torch.Tensor, kernels: None = None, upsample: bool = True) -> torch.Tensor:
        return to_action_grid(features, self.config.map_stride) if upsample else features

    def logits(self, rgbd: torch.Tensor, text: torch.Tensor, clip_grid: torch.Tensor) -> torch.Tensor:
        """(B, 1, H/s, W/s) native logits, for ``action_map_loss`` (as GEM's)."""
        return self.correlate(self.features(rgbd, text, clip_grid), self.kernel(text), upsample=False)

    def forward(self, rgbd: torch.Tensor, text: torch.Tensor, clip_grid: torch.Tensor) -> torch.Tensor:
        return to_action_grid(self.logits(rgbd, text, clip_grid), self.config.map_stride)


class CLIPortPlace(nn.Module):
    """CLIPort transport: two-stream key correlated with rotated crops of a two-stream query map.

    The original CLIPort crops the input before the query network; here the query map is cropped
    after it, as GEM does, because the coarse CLIP grid cannot be rotated with the crop cheaply.

    Differs from GEM in: no relevancy map; both feature maps come from two-stream (RGB-D + dense
    CLIP) encoders instead of UNets with text at the bottleneck.
    """

    def __init__(self, config: BaselineConfig | None = None):
        super().__init__()
        self.config = c = config or BaselineConfig()
        check_kernel_size(c.crop_size)
        check_n_rotations(c.n_rotations)
        self.key_net, self.query_net = TwoStream(c, c.feature_channels), TwoStream(c, c.feature_channels)

    def features(self, rgbd: torch.Tensor, text: torch.Tensor, clip_grid: torch.Tensor) -> torch.Tensor:
        check_inputs(rgbd, text, None, self.config.text_dim, self.key_net.spatial.downsampling)
        check_clip_grid(clip_grid, rgbd.shape[0], self.config.clip_dim)
        return self.key_net(rgbd, text, clip_grid)

    def kernel(self, rgbd: torch.Tensor, text: torch.Tensor, clip_grid: torch.Tensor,
               pick_uv: torch.Tensor) -> torch.Tensor:
        c = self.config
        query = self.query_net(rgbd, text, clip_grid)
        return crop_rotation_stack(query, feature_pixel(pick_uv.long(), c.map_stride), c.crop_size, c.n_rotations)

    def correlate(self, features: torch.Tensor, kernels: torch.Tensor, upsample: bool = True) -> torch.Tensor:
        logits = rotation.correlate(features, kernels, self.config.correlation)
        return to_action_grid(logits, self.config.map_stride) if upsample else logits

    def logits(self, rgbd: torch.Tensor, text: torch.Tensor, clip_grid: torch.Tensor,
               pick_uv: torch.Tensor) -> torch.Tensor:
        """(B, n, H/s, W/s) native logits, for ``action_map_loss`` (as GEM's)."""
        key, kernels = self.features(rgbd, text, clip_grid), self.kernel(rgbd, text, clip_grid, pick_uv)
        return self.correlate(key, kernels, upsample=False)

    def forward(self, rgbd: torch.Tensor, text: torch.Tensor, clip_grid: torch.Tensor,
                pick_uv: torch.Tensor) -> torch.Tensor:
        return to_action_grid(self.logits(rgbd, text, clip_grid, pick_uv), self.config.map_stride)
