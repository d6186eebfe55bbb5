"""Rotation stack, soft disk mask and cross-correlation: the group machinery behind GEM's kernels.

A steerable kernel (Sec. III-B) is one (C, k, k) kernel rotated into n copies, one per rotation bin,
and cross-correlated with a feature map; the n correlation maps are the n angle channels of the
action map. This module holds only that machinery, no learned parameters.

Conventions (``gem_lite.perception.geometry``, no sign flip anywhere): arrays are (..., rows, cols)
with rows along world y and columns along world x; bin i of n is the world yaw theta_i = 2 pi i / n;
rotating an array by theta moves the content at offset (dcol, drow) from the centre to
R(theta) @ (dcol, drow).

Exactness: the bins of the first quadrant (theta < 90 deg) are resampled with ``grid_sample``
(float64 angles, bicubic by default); every other bin is an exact ``rot90`` of a first-quadrant
bin. So the stack is exactly C4-symmetric by construction (bin i + n/4 == rot90 of bin i) and only
off-axis angles carry interpolation error. Kernels must have an odd size so that the pivot is a
pixel centre (an even size puts the pivot half a pixel off and breaks even the 90-degree case).
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F

FFT_FROM_KERNEL = 17
"""``correlate(method="auto")`` uses the FFT from this kernel size up. Measured here (2 shared
cores, batch 8, 160 x 80, n = 36): grouped conv2d fwd+bwd is 2-4x faster at k = 9, the two are
level at k = 17, and the FFT wins clearly from k = 33."""

FFT_ROTATION_CHUNK = 12
"""Rotations per FFT product; bounds the complex (B, chunk, C, Hf, Wf) intermediate."""


def check_n_rotations(n: int) -> int:
    """n must be a positive multiple of 4, so that 90 degrees is a whole number of bins."""
    if not isinstance(n, int) or n < 4 or n % 4:
        raise ValueError(f"n_rotations must be a positive multiple of 4 (got {n!r}) so that 90 degrees "
                         "is an exact roll of the angle axis; use e.g. 8, 36 or the paper's 72")
    return n


def check_kernel_size(k: int) -> int:
    """Kernel sizes must be odd so the rotation pivot is the centre pixel."""
    if not isinstance(k, int) or k < 1 or k % 2 == 0:
        raise ValueError(f"kernel size must be an odd positive integer (got {k!r}) so that the rotation "
                         "pivot is a pixel centre; use e.g. 15 instead of 16")
    return k


def rot90(x: torch.Tensor, quarter_turns: int) -> torch.Tensor:
    """Rotate the last two axes (rows, cols) by ``quarter_turns`` * 90 deg in the kit's convention.

    (dcol, drow) = (1, 0) goes to (0, 1) for one quarter turn: torch's "from the column axis towards
    the row axis". Exact (a permutation), so it is what makes the C4 part of every test exact.
    """
    return torch.rot90(x, quarter_turns, dims=(-1, -2))


def soft_disk_mask(k: int, edge: float = 2.0, device=None, dtype=torch.float32) -> torch.Tensor:
    """(k, k) mask: 1 inside radius r - edge + 0.5, raised-cosine down to 0 at radius r + 0.5.

    r = (k - 1) / 2 is the inscribed radius. Content outside the inscribed disk leaves the window
    when the kernel rotates, so keeping it would break equivariance; the soft edge halves the
    error of a hard disk for rough kernels. Radially symmetric on the pixel
    grid, hence exactly invariant under rot90.
    """
    check_kernel_size(k)
    r = (k - 1) / 2
    ax = torch.arange(k, device=device, dtype=torch.float64) - r
    dist = torch.sqrt(ax[None, :] ** 2 + ax[:, None] ** 2)
    inner, outer = max(r - edge + 0.5, 0.0), r + 0.5
    t = ((dist - inner) / (outer - inner)).clamp(0, 1)
    return (0.5 * (1 + torch.cos(math.pi * t))).to(dtype)


def rotation_angles(n: int) -> torch.Tensor:
    """(n,) float64 yaws theta_i = 2 pi i / n of the bins (``geometry.bin_to_yaw`` for one bin)."""
    return 2 * math.pi * torch.arange(check_n_rotations(n), dtype=torch.float64) / n


def rotate_kernels(kernel: torch.Tensor, angles: torch.Tensor, mode: str = "bicubic") -> torch.Tensor:
    """Rotate each (C, k, k) kernel by each angle about its centre pixel, by resampling.

    | Symbol | Shape        | Description                                           |
    |--------|--------------|-------------------------------------------------------|
    | kernel | (B, C, k, k) | kernels, k odd                                        |
    | angles | (R,)         | yaws in radians (float64 keeps cos/sin accurate)      |
    | return | (B, R, C, k, k) | out[b, j](x) = kernel[b](R(-angles[j]) x), zeros outside |

    ``align_corners=True`` on an odd window makes the centre pixel the exact pivot, and normalised
    coordinates scale rows and columns equally, so a rotation there is a rotation in pixels.
    """
    B, C, k, _ = kernel.shape
    c, s = torch.cos(angles), torch.sin(angles)
    # Sample the input at R(-theta) x: affine_grid's coordinates are (x, y) = (col, row).
    theta = torch.stack([torch.stack([c, s, torch.zeros_like(c)], -1),
                         torch.stack([-s, c, torch.zeros_like(c)], -1)], -2)  # (R, 2, 3)
    grid = F.affine_grid(theta, [len(angles), 1, k, k], align_corners=True)  # (R, k, k, 2)
    grid = grid.to(kernel.dtype).to(kernel.device).repeat(B, 1, 1, 1)  # (B*R, k, k, 2)
    src = kernel.repeat_interleave(len(angles), dim=0)  # (B*R, C, k, k)
    out = F.grid_sample(src, grid, mode=mode, padding_mode="zeros", align_corners=True)
    return out.view(B, len(angles), C, k, k)


def rotation_stack(kernel: torch.Tensor, n: int, mode: str = "bicubic", mask: bool = True) -> torch.Tensor:
    """The n rotated copies {g_i . K}, g_i = 2 pi i / n, of Sec. III-B (the Psi of the paper).

    | Symbol | Shape           | Description                                        |
    |--------|-----------------|----------------------------------------------------|
    | kernel | (B, C, k, k)    | base kernels K (k odd)                             |
    | return | (B, n, C, k, k) | out[:, i] = K rotated by theta_i = 2 pi i / n      |

    Only the n/4 first-quadrant bins are resampled; bin q n/4 + j is ``rot90`` q times of bin j
    (exact). With ``mask`` the soft disk is applied before rotation (so no corner content enters
    the disk) and after it (so resampling leaks nothing outside it).
    """
    if kernel.dim() != 4:
        raise ValueError(f"kernel must be (B, C, k, k), got shape {tuple(kernel.shape)}")
    k = check_kernel_size(kernel.shape[-1])
    if kernel.shape[-2] != k:
        raise ValueError(f"kernel must be square, got {tuple(kernel.shape[-2:])}")
    q = check_n_rotations(n) // 4
    disk = soft_disk_mask(k, device=kernel.device, dtype=kernel.dtype) if mask else None
    base = kernel * disk if mask else kernel
    first = [base[:, None]]  # bin 0 is the kernel itself: no resampling at all
    if q > 1:
        first.append(rotate_kernels(base, rotation_angles(n)[1:q], mode))
    quadrant = torch.cat(first, 1)  # (B, n/4, C, k, k)
    stack = torch.cat([rot90(quadrant, t) for t in range(4)], 1)  # (B, n, C, k, k), bin t*n/4 + j
    return stack * disk if mask else stack


def correlate(features: torch.Tensor, kernels: torch.Tensor, method: str = "auto") -> torch.Tensor:
    """Cross-correlate each sample's feature map with its own n kernels ("same" size, zero padding).

    | Symbol   | Shape           | Description                                    |
    |----------|-----------------|------------------------------------------------|
    | features | (B, C, H, W)    | feature map phi (or the place key map)         |
    | kernels  | (B, n, C, k, k) | steerable kernel stack, one per sample         |
    | return   | (B, n, H, W)    | out[b, i, p] = sum_x <features[b](p + x), kernels[b, i](x)> |

    Eq. 7 (Lemma 2) is the property this correlation has: rotating both operands rotates the
    output. ``method``: "conv2d" (grouped, one call for the batch), "fft", or "auto" (FFT from
    ``FFT_FROM_KERNEL`` up). Both agree to float round-off (tested).
    """
    B, C, H, W = features.shape
    if kernels.dim() != 5 or kernels.shape[0] != B or kernels.shape[2] != C:
        raise ValueError(f"kernels must be (B={B}, n, C={C}, k, k) to match features {tuple(features.shape)}, "
                         f"got {tuple(kernels.shape)}")
    k = check_kernel_size(kernels.shape[-1])
    if method == "auto":
        method = "fft" if k >= FFT_FROM_KERNEL else "conv2d"
    if method == "conv2d":
        return _correlate_conv2d(features, kernels)
    if method == "fft":
        return _correlate_fft(features, kernels)
    raise ValueError(f"method must be 'auto', 'conv2d' or 'fft', got {method!r}")


def _correlate_conv2d(features: torch.Tensor, kernels: torch.Tensor) -> torch.Tensor:
    B, C, H, W = features.shape
    n, k = kernels.shape[1], kernels.shape[-1]
    # groups=B: sample b's C input channels meet only its own n kernels (torch conv2d is a correlation).
    # channels_last: forward + backward 1.2-1.7x faster on CPU here (measured, batch 8, k = 9 and 13).
    nhwc = torch.channels_last
    out = F.conv2d(features.reshape(1, B * C, H, W).contiguous(memory_format=nhwc),
                   kernels.reshape(B * n, C, k, k).contiguous(memory_format=nhwc), padding=k // 2, groups=B)
    return out.reshape(B, n, H, W)  # (B, n, H, W)


def _correlate_fft(features: torch.Tensor, kernels: torch.Tensor) -> torch.Tensor:
    B, C, H, W = features.shape
    n, k = kernels.shape[1], kernels.shape[-1]
    c = k // 2
    size = (H + k - 1, W + k - 1)  # linear (not circular) convolution: no wrap-around
    spec = torch.fft.rfft2(features, s=size)[:, None]  # (B, 1, C, Hf, Wf')
    out = []
    for i in range(0, n, FFT_ROTATION_CHUNK):
        # Correlation = convolution with the flipped kernel; full output index p + c is "same" index p.
        kspec = torch.fft.rfft2(kernels[:, i:i + FFT_ROTATION_CHUNK].flip(-1, -2), s=size)
        full = torch.fft.irfft2((spec * kspec).sum(2), s=size)  # (B, chunk, Hf, Wf)
        out.append(full[..., c:c + H, c:c + W])
    return torch.cat(out, 1)  # (B, n, H, W)
