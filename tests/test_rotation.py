"""Rotation stack, disk mask and correlation: conventions pinned by hand-computed expectations."""
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from gem_lite.models import correlate, rotation_stack, soft_disk_mask
from gem_lite.models import scenes
from gem_lite.models.rotation import rot90, rotate_kernels

torch.set_num_threads(2)


def point_kernel(k: int, dcol: int, drow: int, channels: int = 1) -> torch.Tensor:
    """(1, C, k, k) zeros with a 1 at offset (dcol, drow) from the centre."""
    K = torch.zeros(1, channels, k, k)
    K[0, :, k // 2 + drow, k // 2 + dcol] = 1.0
    return K


def test_rot90_moves_column_offset_to_positive_row_offset():
    # Kit convention: +90 deg maps (dcol, drow) = (2, 0) to R(90)(2, 0) = (0, 2).
    out = rot90(point_kernel(5, 2, 0), 1)[0, 0]
    assert out[2 + 2, 2] == 1 and out.sum() == 1


def test_rotation_stack_bins_follow_world_yaw():
    # A point at (dcol, drow) = (3, 0); bin i of n = 8 is yaw 45 i deg, so the point must go to
    # 3 (cos, sin)(45 i deg): bin 2 -> (0, 3) exactly, bin 1 -> centroid (2.12, 2.12), bin 6 -> (0, -3).
    stack = rotation_stack(point_kernel(9, 3, 0), 8, mask=False)[0, :, 0]  # (8, 9, 9)
    assert stack[2, 4 + 3, 4] == pytest.approx(1.0, abs=1e-6)
    assert stack[6, 4 - 3, 4] == pytest.approx(1.0, abs=1e-6)
    w = stack[1].clamp_min(0)
    rows, cols = torch.meshgrid(torch.arange(9.0) - 4, torch.arange(9.0) - 4, indexing="ij")
    centroid = ((w * cols).sum() / w.sum(), (w * rows).sum() / w.sum())
    assert centroid[0] == pytest.approx(3 / math.sqrt(2), abs=0.15)
    assert centroid[1] == pytest.approx(3 / math.sqrt(2), abs=0.15)


def test_resampled_and_rot90_paths_agree_at_90_degrees():
    # The off-axis bins are resampled, the others are rot90 copies: both must turn the same way.
    K = torch.randn(2, 3, 11, 11, generator=torch.Generator().manual_seed(0))
    resampled = rotate_kernels(K, torch.tensor([math.pi / 2], dtype=torch.float64))[:, 0]
    assert torch.allclose(resampled, rot90(K, 1), atol=1e-5)


def test_stack_of_analytic_kernel_matches_analytic_rotation():
    # Anisotropic blob kernel rendered at 0 deg, rotated by the stack; compared with the same blob
    # rendered at each bin's angle. Bicubic: a few percent (3.6 % when measured).
    rng = np.random.default_rng(0)
    obj = scenes.chiral_object(rng, 2, 4.0)
    k, n = 15, 12
    base = scenes.render(scenes.posed(obj, 7, 7, 0.0), (k, k))[None]
    stack = rotation_stack(base, n, mask=False)[0]
    errors = []
    for i in range(n):
        ref = scenes.render(scenes.posed(obj, 7, 7, 2 * math.pi * i / n), (k, k))
        errors.append(float((stack[i] - ref).norm() / ref.norm()))
    assert max(errors[:: n // 4]) < 1e-5  # the 90-degree multiples are exact
    assert np.mean(errors) < 0.05


def test_soft_disk_mask_shape_and_symmetry():
    m = soft_disk_mask(9)
    assert m[4, 4] == 1 and m[0, 0] == 0 and m[4, 0] < 0.5  # centre kept, corners and rim gone
    assert torch.equal(m, rot90(m, 1)) and torch.equal(m, m.flip(-1))


def test_conv2d_and_fft_agree_and_match_definition():
    g = torch.Generator().manual_seed(1)
    f, kern = torch.randn(2, 3, 12, 10, generator=g), torch.randn(2, 4, 3, 5, 5, generator=g)
    a, b = correlate(f, kern, "conv2d"), correlate(f, kern, "fft")
    assert float((a - b).norm() / a.norm()) < 1e-5
    # out[b, i, p] = sum_x <f[b](p + x), kernel[b, i](x)>, zero padding, written out for one cell
    padded = F.pad(f, (2, 2, 2, 2))
    u, v = 3, 7
    direct = (padded[1, :, u:u + 5, v:v + 5] * kern[1, 2]).sum()
    assert float(a[1, 2, u, v]) == pytest.approx(float(direct), rel=1e-5)


@pytest.mark.parametrize("k", [2, 4, 16])
def test_even_kernel_is_refused(k):
    with pytest.raises(ValueError, match="odd"):
        rotation_stack(torch.zeros(1, 1, k, k), 8)


@pytest.mark.parametrize("n", [6, 0, 10])
def test_n_not_divisible_by_four_is_refused(n):
    with pytest.raises(ValueError, match="multiple of 4"):
        rotation_stack(torch.zeros(1, 1, 5, 5), n)


def test_correlate_checks_shapes():
    with pytest.raises(ValueError, match="kernels must be"):
        correlate(torch.zeros(2, 3, 8, 8), torch.zeros(2, 4, 2, 3, 3))
