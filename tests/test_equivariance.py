"""Equivariance of the GEM heads (Eq. 4, Eq. 5), with mutation controls that must fail the same checks.

Inputs whose transformed version is exact (rot90, analytic blob scenes), the thresholds of
``EquivarianceReport.passed``, and every passing check paired with broken variants that it rejects.
"""
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from gem_lite.models import (Ablation, PickModule, PlaceModule, check_equivariance, decode_action, rotation,
                             rotation_stack, scenes, small_pick_config, small_place_config, soft_disk_mask,
                             track_argmax, with_angle_offset)
from gem_lite.models.rotation import rotation_angles

torch.set_num_threads(2)
N = 24  # 15 deg bins: 30 deg = 2 bins


def pick_model(stride: int = 1, k: int = 15, **kw) -> PickModule:
    torch.manual_seed(0)
    return PickModule(small_pick_config(N, k, stride, **kw))


def place_model(stride: int = 1, k: int = 15) -> PlaceModule:
    torch.manual_seed(0)
    return PlaceModule(small_place_config(N, k, stride))


# ---- mutants: drop-in replacements for rotation.rotation_stack ------------------------------------
ORIGINAL = rotation.rotation_stack


def flipped_sign(kernel, n, mode="bicubic", mask=True):
    """Bin i holds the kernel rotated by -theta_i."""
    return ORIGINAL(kernel, n, mode, mask)[:, (-torch.arange(n)) % n]


def unrotated(kernel, n, mode="bicubic", mask=True):
    """n identical copies."""
    return (kernel * soft_disk_mask(kernel.shape[-1]))[:, None].expand(-1, n, -1, -1, -1)


def pivot_half_pixel_off(kernel, n, mode="bicubic", mask=True):
    """Every bin resampled about a pivot half a pixel right of the centre pixel."""
    B, C, k, _ = kernel.shape
    a = rotation_angles(n)
    c, s = torch.cos(a), torch.sin(a)
    d = 0.5 * 2 / (k - 1)  # half a pixel in normalised coordinates
    # sample at R(-theta)(x - d) + d
    theta = torch.stack([torch.stack([c, s, d - c * d], -1), torch.stack([-s, c, s * d], -1)], -2)
    grid = F.affine_grid(theta, [n, 1, k, k], align_corners=True).float().repeat(B, 1, 1, 1)
    out = F.grid_sample(kernel.repeat_interleave(n, 0), grid, mode=mode, align_corners=True)
    return out.view(B, n, C, k, k) * soft_disk_mask(k)


def offset_by_three_bins(kernel, n, mode="bicubic", mask=True):
    """A constant 45 deg angle offset: perfectly equivariant, but wrong."""
    return torch.roll(ORIGINAL(kernel, n, mode, mask), 3, 1)


MUTANTS = [flipped_sign, unrotated, pivot_half_pixel_off, offset_by_three_bins]


# ---- the correct model -----------------------------------------------------------------------------
@pytest.mark.parametrize("stride", [1, 2])
def test_pick_exact_c4(stride):
    report = check_equivariance(pick_model(stride, 15 if stride == 1 else 9), n_trials=4)
    assert report.c4_error < 1e-4


@pytest.mark.parametrize("stride,k", [(1, 15), (2, 9)])
def test_pick_arbitrary_angle_and_argmax(stride, k):
    report = check_equivariance(pick_model(stride, k), n_trials=20, seed=1)
    assert report.angle_deg == pytest.approx(30)
    assert report.arbitrary_error < 0.05
    assert report.success >= 0.9  # argmax within 1.5 px and 1 bin of g . (old argmax)
    assert report.absolute_bin_within1 >= 0.9 and report.absolute_px_error < 1.0
    assert report.angular_contrast > 0.1  # the kernel is anisotropic: the angle axis carries signal
    assert report.passed()


@pytest.mark.parametrize("stride", [1, 2])
def test_pick_absolute_pose(stride):
    # A chiral pattern at a known cell (row 13, col 6) of a non-square map and at bin 5 (75 deg);
    # the kernel is the same pattern at 0 deg. The argmax must be exactly that cell and bin:
    # catches a constant angle offset, a mirrored convention and a row/column swap.
    model = pick_model(stride, 15 if stride == 1 else 9)
    k, r = model.config.kernel_size, (model.config.kernel_size - 1) / 2
    obj = scenes.chiral_object(np.random.default_rng(3), 8, 0.6 * r)
    template = scenes.render(scenes.posed(obj, r, r, 0.0), (k, k))[None]
    size = (30, 18) if stride == 1 else (26, 18)
    row, col = (13, 6) if stride == 1 else (13, 8)
    scene = scenes.render(scenes.posed(obj, col, row, 2 * math.pi * 5 / N), size)[None]
    with torch.no_grad():
        u, v, i = decode_action(model.correlate(scene, model.kappa.steer(template))[0])
    assert (u // stride, v // stride, i) == (row, col, 5)


def test_place_bi_equivariance():
    report = check_equivariance(place_model(1, 15), n_trials=20, seed=2)
    assert report.c4_error < 1e-4
    assert report.arbitrary_error < 0.05
    assert report.success >= 0.9  # placement moved by 30 deg + shift: pixel and bin follow
    assert report.pick_side_success >= 0.9  # picked object rotated 30 deg: bin shifts by -2
    assert report.absolute_bin_within1 >= 0.9
    assert report.passed()


def test_place_bi_equivariance_at_default_stride():
    report = check_equivariance(place_model(2, 13), n_trials=20, seed=2)
    assert report.c4_error < 1e-4 and report.success >= 0.9 and report.pick_side_success >= 0.9


def test_place_pick_side_exact_quarter_turn():
    # The picked object turned by +90 deg in the query map: the same placement needs delta - 90 deg,
    # i.e. the place bin moves by exactly -n/4, and the place pixel stays.
    model, k = place_model(1, 15), 15
    rng = np.random.default_rng(5)
    obj = scenes.chiral_object(rng, 4, 4.2)
    key = scenes.render(scenes.posed(obj, 20.0, 14.0, 1.0), (33, 33))[None]
    turned = [scenes.render(scenes.posed(obj, 16.0, 16.0, 0.3 + q * math.pi / 2), (33, 33))[None] for q in (0, 1)]
    uv = torch.tensor([[16, 16]])
    with torch.no_grad():
        (u0, v0, i0), (u1, v1, i1) = [decode_action(model.correlate(key, model.kernel_from_query(q, uv))[0])
                                      for q in turned]
    assert (u1, v1) == (u0, v0) == (14, 20)
    assert i1 == (i0 - N // 4) % N


def test_test_pattern_is_chiral_and_anisotropic():
    # An isotropic or mirror-symmetric test kernel would pass the relative checks trivially.
    obj = scenes.chiral_object(np.random.default_rng(0), 4, 4.2)
    K = scenes.render(scenes.posed(obj, 7, 7, 0.0), (15, 15))
    rel = lambda a: float((a - K).norm() / K.norm())
    assert rel(torch.rot90(K, 1, (-1, -2))) > 0.5 and rel(torch.rot90(K, 2, (-1, -2))) > 0.5
    assert rel(K.flip(-1)) > 0.5 and rel(K.flip(-2)) > 0.5


# ---- mutation controls: the same checks must fail ----------------------------------------------------
@pytest.mark.parametrize("mutant", MUTANTS, ids=lambda m: m.__name__)
def test_pick_check_rejects_mutant(monkeypatch, mutant):
    monkeypatch.setattr(rotation, "rotation_stack", mutant)
    report = check_equivariance(pick_model(1, 15), n_trials=10, seed=1)
    assert not report.passed()
    if mutant is offset_by_three_bins:  # invisible to every relative measure...
        assert report.c4_error < 1e-4 and report.success >= 0.9
        assert report.absolute_bin_within1 < 0.5  # ...only the absolute test sees it
    else:
        assert report.c4_error > 1e-2  # at least 100x the threshold


@pytest.mark.parametrize("mutant", [flipped_sign, unrotated, pivot_half_pixel_off], ids=lambda m: m.__name__)
def test_place_check_rejects_mutant(monkeypatch, mutant):
    monkeypatch.setattr(rotation, "rotation_stack", mutant)
    report = check_equivariance(place_model(1, 15), n_trials=10, seed=2)
    assert not report.passed() and report.c4_error > 1e-2


def test_steerable_kernel_ablation_fails_the_check():
    # "w.o Steerable Kernel": all bins equal; the relative errors stay small, contrast collapses.
    report = check_equivariance(pick_model(1, 15, ablation=Ablation(no_steerable_kernel=True)), n_trials=10)
    assert report.angular_contrast < 1e-6 and not report.passed()


# ---- notebook 04's helpers: absolute argmax tracking, the angle-offset mutant ----------------------------------------------------------------
def test_track_argmax_finds_the_object_pose():
    n, k, size = 16, 13, 40
    rng = np.random.default_rng(1)
    r = (k - 1) / 2
    obj = scenes.chiral_object(rng, 8, 0.6 * r)
    stack = rotation_stack(scenes.render(scenes.posed(obj, r, r, 0.0), (k, k))[None], n)
    poses = [(20.0, 12.0, 2 * math.pi * 3 / n), (12.0, 27.0, 2 * math.pi * 10 / n)]
    found = track_argmax(stack, obj, poses, (size, size))
    assert found.tolist() == [[12, 20, 3], [27, 12, 10]]  # (row, column, bin) = (y, x, theta bin)


def test_angle_offset_mutant_rolls_the_stack_and_fails_only_the_absolute_test():
    torch.manual_seed(0)
    model = PickModule(small_pick_config(n_rotations=16, kernel_size=11))
    mutant = with_angle_offset(model, bins=2)
    text = torch.nn.functional.normalize(torch.randn(1, model.config.text_dim), dim=-1)
    with torch.no_grad():
        assert torch.equal(mutant.kernel(text), torch.roll(model.kernel(text), 2, 1))
    assert model.kappa.__class__.__name__ == "SteerableKernel"  # the original is left untouched
    good, bad = (check_equivariance(m, text, n_trials=6, seed=0) for m in (model, mutant))
    assert good.passed()
    assert bad.c4_error < 1e-4 and bad.success >= 0.9  # relative measures cannot see it
    assert bad.absolute_bin_within1 < 0.5 and not bad.passed()
