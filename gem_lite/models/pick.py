"""f_pick, GEM's pick module (Sec. III-B, Fig. 3): phi(o, l) = A(o, l) * R^pick, correlated with kappa(l).

    phi   = UNet A(rgbd, text) (B, C, h, w), times the pick relevancy map R^pick (the circled x)
    kappa = rotation stack of psi(text)      (B, n, C, k, k)
    logits[b, i, p] = sum_x <phi[b](p + x), kappa[b, i](x)>  (B, n, h, w), ``logits``: the training map
    forward = logits upsampled to (B, n, H, W)              for inference (sub-cell argmax)

argmax over (bin i, row u, column v) is the pick action (u, v, theta_pick = 2 pi i / n); see
``gem_lite.models.actions`` for the conversion to a world pose.

Symmetry (Eq. 4): argmax f_pick(g . o^b, l) = g . argmax f_pick(o, l). The head (kappa correlated
with phi) satisfies it given rotation-equivariant features (proof, Lemmas 1-2): exactly for 90
degrees, up to interpolation error otherwise. The UNet A is a plain CNN, so, as in the paper, the
full model is equivariant only approximately (translation exactly, rotation through training with
augmentation).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn as nn

from ..config import ConfigBase
from . import rotation
from .ablations import Ablation
from .core import check_inputs, gate_by_relevancy, to_action_grid
from .steerable_kernel import SteerableKernel
from .unet import UNet


@dataclass(frozen=True)
class PickConfig(ConfigBase):
    text_dim: int = 128
    """D, width of the CLIP sentence embedding: 128 for the bundled tiny model, 512 for ViT-B-32,
    1024 for RN50. Must match the relevancy backend."""
    n_rotations: int = 16
    """n in Sec. III-B (the paper uses 72). 16 (22.5 deg bins) for CPU: correlation cost is linear
    in n (a batch-8 training step: 1.07 CPU-s with n = 24 and a 13-cell place crop, 0.57 with 16
    and 11), and the half-bin error of 11.25 deg stays inside the benchmark's 15 deg tolerance."""
    kernel_size: int = 9
    """k of psi(l), in feature-grid cells (odd). 9 cells at map_stride 2 = 18 px = 5.6 cm, the size
    of a block or a small object part."""
    feature_channels: int = 8
    """C, channels of phi and of the kernel. Correlation cost is linear in C."""
    unet_widths: tuple[int, ...] = (8, 16, 32)
    """Channels per UNet level, finest first (2 downsamplings). The finest level (160 x 80) costs
    most, so it gets the fewest channels."""
    text_channels: int = 16
    """Width the text embedding is projected to before tiling at the UNet bottleneck."""
    kernel_hidden: int = 256
    """Hidden width of the psi MLP."""
    map_stride: int = 2
    """Features, correlation and training loss at 1/s resolution (160 x 80 for 320 x 160); ``forward``
    upsamples the logits back for inference.
    1 = full resolution, 4x the correlation cost."""
    interpolation: str = "bicubic"
    """grid_sample mode for off-axis kernel bins; bicubic avoids bilinear's pull of the argmax
    towards axis-aligned bins."""
    correlation: str = "auto"
    """"conv2d", "fft" or "auto" (FFT from k = 17 up, ``rotation.FFT_FROM_KERNEL``)."""
    ablation: Ablation = field(default_factory=Ablation)
    """Table III switches; this module reads no_relevancy, steers_pick, no_language_kernel."""


class PickModule(nn.Module):
    """f_pick(o, l, R^pick) -> (B, n, H, W) pick logits."""

    def __init__(self, config: PickConfig | None = None):
        super().__init__()
        self.config = c = config or PickConfig()
        self.unet = UNet(4, c.feature_channels, c.unet_widths, c.text_dim, c.text_channels, c.map_stride)
        self.kappa = SteerableKernel(c.text_dim, c.feature_channels, c.kernel_size, c.n_rotations,
                                     c.kernel_hidden, rotate=c.ablation.steers_pick,
                                     language=not c.ablation.no_language_kernel,
                                     interpolation=c.interpolation)

    def features(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None) -> torch.Tensor:
        """phi(o, l) = A(o, l) * R^pick.

        | Symbol    | Shape             | Description                                     |
        |-----------|-------------------|-------------------------------------------------|
        | rgbd      | (B, 4, H, W)      | top-down RGB-D                                  |
        | text      | (B, D)            | pick sentence embedding l_pick                  |
        | relevancy | (B, H, W) or None | R^pick (ignored with the no_relevancy ablation) |
        | return    | (B, C, H/s, W/s)  | phi                                             |
        """
        c = self.config
        check_inputs(rgbd, text, relevancy, c.text_dim, self.unet.downsampling)
        phi = self.unet(rgbd, text)  # A(o, l): (B, C, H/s, W/s)
        return gate_by_relevancy(phi, relevancy, c.map_stride, c.ablation.multiplies_relevancy, "R^pick")

    def kernel(self, text: torch.Tensor) -> torch.Tensor:
        """kappa(l_pick): (B, D) -> (B, n, C, k, k) language steerable kernel (Eq. 6 by construction)."""
        return self.kappa(text)

    def correlate(self, features: torch.Tensor, kernels: torch.Tensor, upsample: bool = True) -> torch.Tensor:
        """(B, C, h, w) phi, (B, n, C, k, k) kappa -> (B, n, s h, s w) pick logits; (B, n, h, w) if not upsample."""
        logits = rotation.correlate(features, kernels, self.config.correlation)  # kappa * phi (proof of Eq. 4)
        return to_action_grid(logits, self.config.map_stride) if upsample else logits

    def logits(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None) -> torch.Tensor:
        """Native-resolution pick logits, for training with ``action_map_loss``.

        | Symbol    | Shape              | Description                                  |
        |-----------|--------------------|----------------------------------------------|
        | rgbd      | (B, 4, H, W)       | top-down RGB-D                               |
        | text      | (B, D)             | l_pick sentence embedding                    |
        | relevancy | (B, H, W) or None  | R^pick                                       |
        | return    | (B, n, H/s, W/s)   | logits on the feature grid (``core.feature_pixel``) |
        """
        return self.correlate(self.features(rgbd, text, relevancy), self.kernel(text), upsample=False)

    def forward(self, rgbd: torch.Tensor, text: torch.Tensor, relevancy: torch.Tensor | None) -> torch.Tensor:
        """Pick logits upsampled to the action grid, for inference (sub-cell argmax, ``decode_action``).

        | Symbol    | Shape             | Description                      |
        |-----------|-------------------|----------------------------------|
        | rgbd      | (B, 4, H, W)      | top-down RGB-D                   |
        | text      | (B, D)            | l_pick sentence embedding        |
        | relevancy | (B, H, W) or None | R^pick                           |
        | return    | (B, n, H, W)      | pick logits over (bin, row, col) |
        """
        return to_action_grid(self.logits(rgbd, text, relevancy), self.config.map_stride)
