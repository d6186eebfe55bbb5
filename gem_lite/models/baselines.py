"""The Table I baselines, as siblings of ``PickModule`` / ``PlaceModule`` (same methods, same order).

Transporter-Lan (Zeng et al. 2020, with the text at the bottleneck of every stream, as in the
CLIPort paper's Transporter-Lan) and a CLIPort-style two-stream model (Shridhar et al. 2021, Fig. 2
there). Written from the papers' descriptions, at the same CPU scale as GEM (map stride, widths,
n, crop) so that a comparison measures the method, not the budget. Neither uses relevancy maps;
neither has a steerable kernel, so neither guarantees Eq. 4.

Both place modules crop before the query network, as the originals: the RGB-D window at the pick
(the same P x P window as GEM's, ``place.window_size``) is rotated n times and the query network
runs on each rotated window; the centre k x k cells of its output (GEM's crop_size) are the
kernel of that bin. GEM instead rotates the output of one C4-averaged pass (``place``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..config import ConfigBase
from ..errors import InputError
from . import rotation
from .core import check_inputs, to_action_grid
from .place import PlaceConfig, crop_windows, window_size
from .rotation import check_kernel_size, check_n_rotations, soft_disk_mask
from .unet import UNet, conv_block


@dataclass(frozen=True)
class BaselineConfig(ConfigBase):
    """Both baselines' sizes. Measured at place crop 11 with ``benchmarks/bench_models.py`` (1
    thread, batch 8, median of 5, load average 3.5 on 2 cores): training step 0.38 CPU-s GEM, 0.30
    Transporter-Lan, 0.57 CLIPort-style (the previous baselines, query crop after the network and
    one language fusion: 0.29 and 0.43); parameters (pick, place) 120k + 72k, 36k + 72k, 80k + 160k."""

    text_dim: int = 128
    """D of the CLIP sentence embedding (as PickConfig)."""
    clip_dim: int = 128
    """D_clip of the dense CLIP patch grid (CLIPort semantic stream); the joint space, = text_dim."""
    pick_rotations: int = 1
    """Pick bins. 1 as in the released Transporter and CLIPort agents (suction: no pick angle);
    Transporter-Lan accepts a multiple of 4 (n input rotations, n UNet passes)."""
    n_rotations: int = 16
    """n, place bins (Transporter uses 36; 16 here to match the GEM CPU default)."""
    crop_size: int = PlaceConfig.crop_size
    """Place kernel size k in feature cells (odd), GEM's (``PlaceConfig.crop_size``), so that the
    comparison measures the method. Transporter's 64 px crop is 33 cells here."""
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

    Differs from the original Transporter-Lan in: a stride-2 UNet with (8, 16, 32) channels
    instead of a full-resolution ResNet; one pick bin by default, as the released suction agents.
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


def rotated_windows(x: torch.Tensor, centres: torch.Tensor, size: int, n: int) -> torch.Tensor:
    """(B, n, C, size, size): the windows of ``x`` (B, C, h, w) at the (B, 2) cells, rotated by
    2 pi i / n about their centre (bicubic, zeros where the rotation brings in the outside)."""
    return rotation.rotation_stack(crop_windows(x, centres, size), n, mask=False)


def window_kernels(query: torch.Tensor, B: int, n: int, k: int) -> torch.Tensor:
    """(B n, C, m, m) query outputs on rotated windows -> (B, n, C, k, k): the centre k x k cells,
    times the soft disk (what is outside it leaves the window when the object turns)."""
    e = (query.shape[-1] - k) // 2
    kernels = query[..., e:e + k, e:e + k]
    return kernels.reshape(B, n, *kernels.shape[1:]) * soft_disk_mask(k, device=query.device, dtype=query.dtype)


class TransporterLanPlace(nn.Module):
    """Transporter-Lan transport: key UNet(o, l) correlated with query-UNet outputs of rotated crops.

    Differs from GEM in: no relevancy map; the query UNet runs on each of the n rotated RGB-D
    windows (n passes) instead of one C4-averaged pass whose output is rotated.

    Differs from the original (Ravens / CLIPort's Transporter-Lan) in: UNets at stride 2 with
    (8, 16, 32) channels instead of ResNets at full resolution; n = 16 instead of 36; the kernel is
    11 cells = 22 px instead of a 64 px crop (``rotation.correlate`` forward + backward at batch 8,
    n = 16, C = 4 on the 160 x 80 feature grid, one thread of a loaded machine: 0.08 CPU-s with
    k = 11 (conv2d) and 0.26 with k = 33, the 64 px crop at stride 2 (FFT, the "auto" choice):
    3x, not the (64/22)^2 = 8.5x of a direct correlation); the query sees a 41 px window around it.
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
        """(B, n, C, k, k): the query UNet on the n rotated RGB-D windows at the pick pixels (B, 2)."""
        c = self.config
        B, n = rgbd.shape[0], c.n_rotations
        windows = rotated_windows(rgbd, pick_uv.long(), window_size(c.crop_size, c.map_stride), n)
        query = self.query_net(windows.flatten(0, 1), text.repeat_interleave(n, 0))  # (B n, C, k + 2e, k + 2e)
        return window_kernels(query, B, n, c.crop_size)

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
    """CLIPort's two-stream encoder (its Fig. 2), CPU-sized.

    spatial  = UNet on RGB-D, no language (CLIPort's spatial stream is language-free)
    semantic = 1x1 projection of the dense CLIP grid, then one decoder layer per spatial decoder
               level (bottleneck first): resize to that level, concatenate the spatial level's
               activations (lateral connection spatial -> semantic), conv block, and multiply
               element-wise by a projection of the sentence embedding (language fusion at each layer)
    output   = spatial head + semantic head (CLIPort's additive fusion of the two streams)

    | Symbol    | Shape              | Description                                       |
    |-----------|--------------------|---------------------------------------------------|
    | rgbd      | (B, 4, H, W)       | top-down RGB-D (or rotated windows of it)         |
    | text      | (B, D)             | sentence embedding                                |
    | clip_grid | (B, D_clip, m, n)  | dense CLIP patch features on the same area, any resolution |
    | return    | (B, C, H/s, W/s)   | logits or features                                |
    """

    def __init__(self, c: BaselineConfig, out_channels: int):
        super().__init__()
        self.spatial = UNet(4, out_channels, c.unet_widths, 0, 0, c.map_stride)
        levels = tuple(reversed(c.unet_widths))  # decoder widths, bottleneck first
        width = levels[0]
        self.clip_proj = nn.Conv2d(c.clip_dim, width, 1)
        self.decoder = nn.ModuleList(conv_block(w_in + w, w) for w_in, w in zip((width,) + levels[:-1], levels))
        self.text_proj = nn.ModuleList(nn.Linear(c.text_dim, w) for w in levels)
        self.head = nn.Conv2d(levels[-1], out_channels, 1)

    def forward(self, rgbd: torch.Tensor, text: torch.Tensor, clip_grid: torch.Tensor) -> torch.Tensor:
        laterals = []
        spatial = self.spatial(rgbd, decoder=laterals)  # (B, C, h, w); laterals coarse -> fine
        sem = self.clip_proj(clip_grid)
        for block, proj, lateral in zip(self.decoder, self.text_proj, laterals):
            sem = F.interpolate(sem, size=lateral.shape[-2:], mode="bilinear", align_corners=False)
            sem = block(torch.cat([sem, lateral], 1)) * proj(text)[:, :, None, None]
        return spatial + self.head(sem)


def check_clip_grid(clip_grid: torch.Tensor, batch: int, clip_dim: int) -> None:
    if clip_grid.dim() != 4 or clip_grid.shape[:2] != (batch, clip_dim):
        raise InputError(f"clip_grid must be (B={batch}, D_clip={clip_dim}, m, n) dense CLIP patch features "
                         f"(from the relevancy code), got {tuple(clip_grid.shape)}")


class CLIPortPick(nn.Module):
    """CLIPort attention: the two-stream map is the pick map (one bin, as the released agent).

    Differs from GEM in: no relevancy map and no kernel; CLIP enters as dense patch features
    decoded by a second stream (not as a relevancy map); a single pick angle.

    Differs from the original CLIPort in: the spatial stream is a stride-2 UNet with (8, 16, 32)
    channels, not a ResNet at full resolution; the semantic stream decodes the kit's dense CLIP
    grid (tiny-sim patch embeddings spread to pixels and pooled to 1/4, ``training.data.dense_clip``)
    with three decoder layers instead of CLIP ResNet50's feature pyramid (tiny-sim is a ViT and
    has none); sizes for the CPU, as GEM's.
    """

    def __init__(self, config: BaselineConfig | None = None):
        super().__init__()
        self.config = c = config or BaselineConfig()
        if c.pick_rotations != 1:
            raise InputError("CLIPortPick has one pick bin (pick_rotations=1); rotated CLIP grids are not supported")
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
    """CLIPort transport: two-stream key correlated with the query stream on rotated crops.

    As the original, the crop comes before the query network: the RGB-D window at the pick and
    the dense CLIP window over the same area are rotated n times together and the query two-stream
    network runs on each; the centre k x k cells of its output are the kernel of that bin.

    Differs from GEM in: no relevancy map; both feature maps come from two-stream (RGB-D + dense
    CLIP) encoders instead of UNets with text at the bottleneck; n query passes.

    Differs from the original CLIPort in: the streams (see ``CLIPortPick``); n = 16, not 36; a
    22 px kernel from a 41 px window instead of a 64 px crop; the original re-encodes the rotated
    RGB crop with CLIP, here the precomputed dense grid is cropped and rotated (1/4 resolution,
    11 x 11 cells), so no CLIP forward pass runs inside training.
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
        """(B, n, C, k, k): the query streams on the n rotated RGB-D and dense CLIP windows at the picks."""
        c = self.config
        B, n, H = rgbd.shape[0], c.n_rotations, rgbd.shape[-2]
        size = window_size(c.crop_size, c.map_stride)
        f = H // clip_grid.shape[-2]  # dense grid stride in action pixels (4 in training)
        windows = rotated_windows(rgbd, pick_uv.long(), size, n)
        clip_windows = rotated_windows(clip_grid, torch.div(pick_uv.long(), f, rounding_mode="floor"),
                                       math.ceil(size / f) | 1, n)  # odd, covers the RGB-D window
        query = self.query_net(windows.flatten(0, 1), text.repeat_interleave(n, 0), clip_windows.flatten(0, 1))
        return window_kernels(query, B, n, c.crop_size)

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
