"""f_place, GEM's place module (Sec. III-B): key features correlated with an image-crop-conditioned kernel.

    key    = UNet_key(rgbd, text) * R^place                          (B, C, h, w)
    window = the P x P RGB-D crop centred on the pick pixel           (B, 4, P, P), P = s (k + 2e) - s + 1
    psi    = mean_q rot90^-q UNet_query(rot90^q window, text)         (B, C, k + 2e, k + 2e), C4-averaged
    kernel = psi rotated n times, centre-cropped to k, soft disk      (B, n, C, k, k)
    logits[b, i, p] = sum_x <key[b](p + x), kernel[b, i](x)>          (B, n, h, w), ``logits``: the training map
    forward = logits upsampled to (B, n, H, W)                        for inference

argmax gives (u, v, delta theta): the place pixel and the *relative* yaw delta = 2 pi i / n applied
to the held object (place yaw = pick yaw + delta, ``gem_lite.models.actions``).

The query network sees only the window (crop before the network, as the paper's image-crop-
conditioned kernel and Transporter's query), and its output is averaged over the four quarter
turns of the window, so psi(rot90 window) = rot90 psi(window) exactly. The query sees no relevancy:
GEM gates only the key with R^place (Fig. 3), and the picked object is the crop itself.

Measured (``tests/test_equivariance.py``):
* pick side of Eq. 5 for the whole module on untrained weights: turning the RGB-D window about the
  pick by 90 degrees rolls the place logits by exactly -n/4 bins wherever the key network cannot
  see the window (relative error < 1e-4); the old design (crop of a whole-scene query map) fails it.
* the head (key map, kernel stack, correlation) on given feature maps: exact for 90 degrees on both
  sides (< 1e-4); at 30 degrees >= 90 % of the argmaxes follow within 1.5 px and 1 bin, on both
  sides (``check_place_equivariance``).
The place side of the whole module (moving the placement) is exact only for translations: the key
UNet is a plain CNN (as in the paper).

Crop: psi is computed on a window larger than k (by e = ceil(0.21 k) + 2 cells) and each rotated
copy is centre-cropped to k, so the corners of every rotated kernel hold real content.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..config import ConfigBase
from ..errors import InputError
from . import rotation
from .ablations import Ablation
from .core import check_inputs, feature_pixel, gate_by_relevancy, to_action_grid
from .rotation import check_kernel_size, check_n_rotations, soft_disk_mask
from .steerable_kernel import steerable_kernel
from .unet import UNet


@dataclass(frozen=True)
class PlaceConfig(ConfigBase):
    text_dim: int = 128
    """D of the CLIP sentence embedding (128 bundled tiny model, 512 ViT-B-32, 1024 RN50)."""
    n_rotations: int = 16
    """n, bins of delta theta (paper: 72). 16 (22.5 deg) for CPU, as the pick module."""
    crop_size: int = 21
    """k of the place kernel in feature cells (odd). 21 cells at stride 2 = 42 px = 13 cm: a Hanoi
    ring (radius 4 cm) grasped on its rim still shows its hole; Transporter uses 64 px (20 cm).
    Chosen on val seeds against 11 (``benchmarks/choose_place_crop.py``); see the README
    ("What differs from the CLIPort benchmark") for the figures and the cost."""
    feature_channels: int = 4
    """C of the key and query features. The place correlation is the costliest op, linear in C."""
    unet_widths: tuple[int, ...] = (8, 16, 32)
    """Channels per level of both UNets, finest first. The query UNet runs on 4 turns of a 69 x 69
    window per sample (41 x 41 at k = 11, where a GEM training step at batch 8 took 0.38 CPU-s
    against 0.43 with the old whole-scene query UNet: ``benchmarks/bench_models.py``, 1 thread,
    load average 3.5 on 2 cores)."""
    text_channels: int = 16
    """Width of the projected text at each UNet bottleneck."""
    map_stride: int = 2
    """Features and correlation at 1/s resolution, logits upsampled back (see PickConfig)."""
    interpolation: str = "bicubic"
    """grid_sample mode for off-axis bins of the crop."""
    correlation: str = "auto"
    """"conv2d", "fft" or "auto" (FFT from k = 17)."""
    ablation: Ablation = field(default_factory=Ablation)
    """Table III switches; this module reads no_relevancy and steers_place."""


def crop_margin(k: int) -> int:
    """e: extra cells on each side so the corners of a rotated k window stay inside the big disk."""
    return math.ceil((math.sqrt(2) - 1) / 2 * k) + 2


def window_size(k: int, stride: int) -> int:
    """P, the odd side in action pixels of the image window whose stride-s features are k + 2e cells
    with the centre cell on the window's centre pixel: s (k + 2e) - s + 1."""
    return stride * (k + 2 * crop_margin(k)) - stride + 1


def crop_windows(x: torch.Tensor, centres: torch.Tensor, size: int) -> torch.Tensor:
    """(B, C, size, size) windows of ``x`` (B, C, h, w) centred on the (B, 2) int cells (row, col); zeros outside."""
    B, C, h, w = x.shape
    if centres.shape != (B, 2) or (centres < 0).any() or (centres[:, 0] >= h).any() or (centres[:, 1] >= w).any():
        raise InputError(f"centres must be (B={B}, 2) cells inside {(h, w)}, got {centres.tolist()}")
    padded = F.pad(x, (size // 2,) * 4)  # zeros beyond the workspace
    return torch.stack([padded[b, :, u:u + size, v:v + size] for b, (u, v) in enumerate(centres.tolist())])


def steer_window(window: torch.Tensor, k: int, n: int, mode: str = "bicubic", rotate: bool = True) -> torch.Tensor:
    """(B, C, k + 2e, k + 2e) window -> (B, n, C, k, k): bin i = the window rotated by 2 pi i / n,
    centre-cropped to k, times the soft disk (bin i + n/4 = rot90 of bin i, exactly). rotate=False
    (the "w.o Steerable Kernel" ablation): n copies of the unrotated crop."""
    extra = crop_margin(k)
    if window.shape[-1] != k + 2 * extra or window.shape[-2] != k + 2 * extra:
        raise InputError(f"window must be {k + 2 * extra} cells square for k = {k}, got {tuple(window.shape[-2:])}")
    if not rotate:
        return steerable_kernel(window[..., extra:extra + k, extra:extra + k], n, rotate=False)
    stack = rotation.rotation_stack(window, n, mode=mode)  # (B, n, C, big, big)
    stack = stack[..., extra:extra + k, extra:extra + k]  # (B, n, C, k, k)
    return stack * soft_disk_mask(k, device=window.device, dtype=window.dtype)


def crop_rotation_stack(query: torch.Tensor, centres: torch.Tensor, k: int, n: int,
                        mode: str = "bicubic") -> torch.Tensor:
    """Rotated crops of a feature map ``query`` around each sample's pivot cell.

    | Symbol  | Shape           | Description                                          |
    |---------|-----------------|------------------------------------------------------|
    | query   | (B, C, h, w)    | feature (or image) map                               |
    | centres | (B, 2) int      | pivot cells (row, col) on that grid                  |
    | return  | (B, n, C, k, k) | bin i = the neighbourhood of the pivot rotated by 2 pi i / n |
    """
    check_kernel_size(k)
    return steer_window(crop_windows(query, centres, k + 2 * crop_margin(k)), k, n, mode)


def c4_average(net, window: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
    """mean over q of rot90^-q net(rot90^q window, text): exactly C4-equivariant for any square net.

    | Symbol | Shape        | Description                       |
    |--------|--------------|-----------------------------------|
    | window | (B, 4, P, P) | RGB-D windows                     |
    | text   | (B, D)       | sentence embeddings               |
    | return | (B, C, m, m) | net output averaged over the four quarter turns |
    """
    B = window.shape[0]
    turned = torch.cat([rotation.rot90(window, q) for q in range(4)])  # (4B, 4, P, P), block q = turn q
    out = net(turned, text.repeat(4, 1))  # (4B, C, m, m)
    return sum(rotation.rot90(out[q * B:(q + 1) * B], -q) for q in range(4)) / 4


class PlaceModule(nn.Module):
    """f_place(o, l, R^place, pick pixel) -> (B, n, H, W) place logits.

    ``key_net`` sees the whole top-down RGB-D and the text; ``query_net`` only the pick window.
    """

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

    @property
    def window_px(self) -> int:
        """P, side of the RGB-D window the query network sees (odd): s (k + 2e) - s + 1 action pixels,
        so the stride-s stem maps it to k + 2e cells whose centre cell sits on the pick pixel."""
        return window_size(self.config.crop_size, self.config.map_stride)

    def kernel(self, rgbd: torch.Tensor, text: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """(B, n, C, k, k): psi of the RGB-D window around the pick pixels (B, 2) (row, col), steered.

        The window is centred on the pick pixel itself; the key's cell holding that pixel is its
        pivot, so at map_stride 2 kernel and key centres are up to one action pixel apart.
        """
        c = self.config
        check_inputs(rgbd, text, None, c.text_dim, self.query_net.downsampling)
        window = crop_windows(rgbd, pick_uv.long(), self.window_px)  # (B, 4, P, P)
        psi = c4_average(self.query_net, window, text)  # (B, C, k + 2e, k + 2e)
        return steer_window(psi, c.crop_size, c.n_rotations, c.interpolation, c.ablation.steers_place)

    def kernel_from_query(self, query: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """The steering half of ``kernel`` on a given (B, C, h, w) query feature map: crop the window
        around the pick cell and rotate it (for head checks on synthetic features)."""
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
