"""The small UNet A of the pick and place modules, with the text embedding at the bottleneck.

Sec. III-B: "The encoded language vector is concatenated onto the descriptor of every pixel in the
bottleneck layer of A." Here the (B, D) embedding first goes through a linear layer to
``text_channels`` (a 1x1 convolution over D tiled channels is the same map, at a fraction of the
cost when D = 512 or 1024), then is tiled over the bottleneck and concatenated.

Only translation-equivariant: the proof of Eq. 4 assumes phi(g . o) = g . phi(o), which a plain
CNN meets only approximately (the paper relies on skip connections and augmentation).

CPU shape: a strided stem puts the whole network at 1 / ``out_stride`` of the input resolution;
the action maps are upsampled back to (H, W) by the modules (``core.to_action_grid``).
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..errors import InputError


def conv_block(c_in: int, c_out: int, convs: int = 2) -> nn.Sequential:
    """``convs`` 3x3 convolutions with ReLU. No batch norm: training batches are small (B = 1 works)."""
    layers = []
    for i in range(convs):
        layers += [nn.Conv2d(c_in if i == 0 else c_out, c_out, 3, padding=1), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class UNet(nn.Module):
    """Encoder-decoder with skip connections; optional text at the bottleneck.

    Args:
        in_channels: input channels (4 for RGB-D).
        out_channels: feature channels C of the output.
        widths: channels per level, finest first; len(widths) - 1 max-pool downsamplings.
        text_dim: D of the sentence embedding, or 0 for a UNet without text.
        text_channels: width of the projected text tiled at the bottleneck.
        out_stride: 1 or 2; 2 makes the stem a stride-2 convolution (4x fewer pixels everywhere).
        finest_convs: 3x3 convolutions in the encoder and decoder blocks of the finest level (the
            coarser levels always have 2). 1 by default: that level holds 16x the pixels of the
            bottleneck and costs most of the UNet; one conv there (after the stem conv) cut one
            UNet's forward + backward at batch 8, 320 x 160, from ~0.17 s to ~0.14 s CPU (1 thread).
    """

    def __init__(self, in_channels: int, out_channels: int, widths: tuple[int, ...] = (8, 16, 32),
                 text_dim: int = 0, text_channels: int = 16, out_stride: int = 2, finest_convs: int = 1):
        super().__init__()
        if out_stride not in (1, 2):
            raise InputError(f"out_stride must be 1 or 2, got {out_stride}")
        if finest_convs not in (1, 2):
            raise InputError(f"finest_convs must be 1 (fast default) or 2 (a plain UNet block), got {finest_convs}")
        self.text_dim, self.out_stride = text_dim, out_stride
        self.downsampling = out_stride * 2 ** (len(widths) - 1)
        self.stem = nn.Sequential(nn.Conv2d(in_channels, widths[0], 3, stride=out_stride, padding=1),
                                  nn.ReLU(inplace=True))
        self.down = nn.ModuleList(conv_block(a, b, finest_convs if i == 0 else 2)
                                  for i, (a, b) in enumerate(zip((widths[0],) + widths[:-2], widths[:-1])))
        bottleneck_in = widths[-2] if len(widths) > 1 else widths[0]
        self.text_proj = nn.Linear(text_dim, text_channels) if text_dim else None
        self.bottleneck = conv_block(bottleneck_in + (text_channels if text_dim else 0), widths[-1])
        self.up = nn.ModuleList(conv_block(widths[i + 1] + widths[i], widths[i], finest_convs if i == 0 else 2)
                                for i in reversed(range(len(widths) - 1)))
        self.head = nn.Conv2d(widths[0], out_channels, 1)
        self.to(memory_format=torch.channels_last)  # oneDNN runs these small-channel convs ~2x faster NHWC

    def forward(self, x: torch.Tensor, text: torch.Tensor | None = None,
                decoder: list | None = None) -> torch.Tensor:
        """
        | Symbol  | Shape               | Description                                |
        |---------|---------------------|--------------------------------------------|
        | x       | (B, C_in, H, W)     | input image; H, W multiples of downsampling |
        | text    | (B, D) or None      | sentence embedding (required iff text_dim) |
        | decoder | list or None        | if given, receives the bottleneck and every decoder level's output, coarse first (the CLIPort laterals) |
        | return  | (B, C, H/s, W/s)    | features, s = out_stride                   |
        """
        if (text is None) != (self.text_proj is None):
            raise InputError("this UNet was built with text_dim="
                             f"{self.text_dim}; pass text exactly when text_dim > 0")
        h = self.stem(x.contiguous(memory_format=torch.channels_last))  # (B, w0, H/s, W/s)
        skips = []
        for i, block in enumerate(self.down):
            h = block(h if i == 0 else F.max_pool2d(h, 2))
            skips.append(h)
        if self.down:
            h = F.max_pool2d(h, 2)  # bottleneck resolution: (H/s, W/s) / 2^(levels-1)
        if self.text_proj is not None:
            t = self.text_proj(text)[:, :, None, None].expand(-1, -1, *h.shape[-2:])
            h = torch.cat([h, t], 1)  # text on every bottleneck pixel (Sec. III-B)
        h = self.bottleneck(h)
        if decoder is not None:
            decoder.append(h)
        for block, skip in zip(self.up, reversed(skips)):
            h = block(torch.cat([F.interpolate(h, size=skip.shape[-2:], mode="nearest"), skip], 1))
            if decoder is not None:
                decoder.append(h)
        return self.head(h)
