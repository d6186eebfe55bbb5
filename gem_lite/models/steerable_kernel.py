"""The language steerable kernel generator kappa(l) of Sec. III-B: psi(l), then the rotation stack.

psi maps the CLIP sentence embedding to a (C, k, k) kernel; kappa rotates it into the n bins,
kappa(l) = {g_0 . psi(l), ..., g_{n-1} . psi(l)}. Because every copy is an exact rotation of one
kernel, the stack satisfies the steerability constraint (Eq. 6) for trivial input fields and the
regular representation over bins: rotating the kernel by g_j permutes the bins (rho_out(g)), which
is Lemma 1 of the proof. For multiples of 90 degrees this is exact; for other bins it holds up to
interpolation error (measured by ``gem_lite.models.check_equivariance``).

Band limit: a freshly initialised psi emits white-noise-like kernels, which rotate badly (8-13 %
error at 30 degrees, the ``arbitrary_error`` of ``check_equivariance``). psi therefore emits an m x m kernel, m = (k + 1) / 2,
and upsamples it bicubically to k x k (align_corners: the m samples land on every other pixel), so
the kernel never holds frequencies above half the pixel Nyquist limit.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from . import rotation
from .rotation import check_kernel_size, check_n_rotations, soft_disk_mask


def band_limit(coarse: torch.Tensor, k: int) -> torch.Tensor:
    """(B, C, m, m) -> (B, C, k, k), k = 2m - 1, bicubic; then the soft disk mask."""
    fine = F.interpolate(coarse, size=(k, k), mode="bicubic", align_corners=True)
    return fine * soft_disk_mask(k, device=coarse.device, dtype=coarse.dtype)


class LanguageKernel(nn.Module):
    """psi: (B, D) sentence embedding -> (B, C, k, k) band-limited kernel (a two-layer MLP)."""

    def __init__(self, text_dim: int, channels: int, kernel_size: int, hidden: int = 256):
        super().__init__()
        self.channels, self.kernel_size = channels, check_kernel_size(kernel_size)
        self.coarse = (kernel_size + 1) // 2
        self.mlp = nn.Sequential(nn.Linear(text_dim, hidden), nn.ReLU(inplace=True),
                                 nn.Linear(hidden, channels * self.coarse ** 2))

    def forward(self, text: torch.Tensor) -> torch.Tensor:
        B = text.shape[0]
        coarse = self.mlp(text).view(B, self.channels, self.coarse, self.coarse)  # (B, C, m, m)
        return band_limit(coarse, self.kernel_size)  # (B, C, k, k)


class StaticKernel(nn.Module):
    """The "w.o Lan-cond Kernel" ablation: one learned kernel, the same for every instruction."""

    def __init__(self, channels: int, kernel_size: int):
        super().__init__()
        self.kernel_size = check_kernel_size(kernel_size)
        m = (kernel_size + 1) // 2
        self.coarse = nn.Parameter(torch.randn(1, channels, m, m) / m)

    def forward(self, text: torch.Tensor) -> torch.Tensor:
        return band_limit(self.coarse, self.kernel_size).expand(text.shape[0], -1, -1, -1)


def steerable_kernel(base: torch.Tensor, n: int, rotate: bool = True, mode: str = "bicubic") -> torch.Tensor:
    """kappa's second half: the n-bin stack of a base kernel psi(l).

    | Symbol | Shape           | Description                                               |
    |--------|-----------------|-----------------------------------------------------------|
    | base   | (B, C, k, k)    | psi(l), or any base kernel                                |
    | return | (B, n, C, k, k) | bin i = base rotated by 2 pi i / n; with rotate=False (the |
    |        |                 | "w.o Steerable Kernel" ablation) n unrotated masked copies |
    """
    if not rotate:
        masked = base * soft_disk_mask(base.shape[-1], device=base.device, dtype=base.dtype)
        return masked[:, None].expand(-1, check_n_rotations(n), -1, -1, -1)
    return rotation.rotation_stack(base, n, mode=mode)


class SteerableKernel(nn.Module):
    """kappa(l) = rotation stack of psi(l) (Sec. III-B, Fig. 3 bottom branch).

    Args:
        text_dim: D of the sentence embedding.
        channels: C, must equal the feature channels it is correlated with.
        kernel_size: k (odd).
        n_rotations: n (multiple of 4).
        hidden: psi's hidden width.
        rotate: False for the "w.o Steerable Kernel" ablation.
        language: False for the "w.o Lan-cond Kernel" ablation (static learned kernel).
        interpolation: ``grid_sample`` mode for the off-axis bins.
    """

    def __init__(self, text_dim: int, channels: int, kernel_size: int, n_rotations: int, hidden: int = 256,
                 rotate: bool = True, language: bool = True, interpolation: str = "bicubic"):
        super().__init__()
        self.n_rotations, self.rotate, self.interpolation = check_n_rotations(n_rotations), rotate, interpolation
        self.psi = (LanguageKernel(text_dim, channels, kernel_size, hidden) if language
                    else StaticKernel(channels, kernel_size))

    def forward(self, text: torch.Tensor) -> torch.Tensor:
        """(B, D) text -> (B, n, C, k, k) kernel stack."""
        return self.steer(self.psi(text))

    def steer(self, base: torch.Tensor) -> torch.Tensor:
        """(B, C, k, k) base kernel -> (B, n, C, k, k) stack, honouring the ablation switch."""
        return steerable_kernel(base, self.n_rotations, self.rotate, self.interpolation)
