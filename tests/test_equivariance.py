"""Equivariance of the GEM heads (Eq. 4, Eq. 5), with mutation controls that must fail the same checks.

Inputs whose transformed version is exact (rot90, analytic blob scenes), the thresholds of
``EquivarianceReport.passed``, and every passing check paired with broken variants that it rejects.
"""
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from gem_lite.models import (Ablation, PickConfig, PickModule, PlaceConfig, PlaceModule, check_equivariance,
                             decode_action, rotation, rotation_stack, scenes, small_pick_config, small_place_config,
                             soft_disk_mask, track_argmax, with_angle_offset)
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


# ---- Eq. 5, pick side, for the whole place module (networks included, untrained) ------------------
def toy_observation(rng, pick, shape=(320, 160)) -> torch.Tensor:
    """(1, 4, H, W) RGB-D: grey floor, eight random boxes, and a chiral L-shaped object on the pick pixel."""
    H, W = shape
    x = torch.zeros(1, 4, H, W)
    x[:, :3] = 0.3
    for _ in range(8):
        u, v = rng.integers(0, H - 12), rng.integers(0, W - 12)
        a, b = rng.integers(6, 14, 2)
        x[0, :3, u:u + a, v:v + b] = torch.from_numpy(rng.uniform(0, 1, (3, 1, 1))).float()
        x[0, 3, u:u + a, v:v + b] = float(rng.uniform(0.01, 0.05))
    u, v = pick
    x[0, :3, u - 6:u + 7, v - 3:v + 4] = torch.tensor([0.9, 0.1, 0.1])[:, None, None]
    x[0, 3, u - 6:u + 7, v - 3:v + 4] = 0.04
    x[0, :3, u + 3:u + 7, v + 3:v + 9] = torch.tensor([0.1, 0.1, 0.9])[:, None, None]
    x[0, 3, u + 3:u + 7, v + 3:v + 9] = 0.02
    return x


def old_kernel(self, rgbd, text, pick_uv):
    """The previous design: the query UNet on the whole scene, then a rotated crop of its features."""
    from gem_lite.models.core import feature_pixel
    from gem_lite.models.place import crop_rotation_stack
    c = self.config
    return crop_rotation_stack(self.query_net(rgbd, text), feature_pixel(pick_uv.long(), c.map_stride),
                               c.crop_size, c.n_rotations)


def pick_side_module_error(model: PlaceModule, seed: int, pick=(50, 80)) -> tuple[float, float]:
    """(logits error far from the pick, kernel error) when the RGB-D window about the pick turns 90 deg.

    Expected: the place logits and the kernel stack roll by -n/4 (new bin i = old bin i + n/4). The logits are compared
    on native rows >= 80 (action rows >= 160), over 100 px from the pick: outside what the key
    UNet and the correlation can see of the window, so the key there is unchanged.
    """
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    rgbd = toy_observation(rng, pick)
    text = F.normalize(torch.randn(1, model.config.text_dim), dim=-1)
    relevancy = torch.rand(1, 320, 160)
    u, v = pick
    h = model.window_px // 2
    turned = rgbd.clone()
    turned[..., u - h:u + h + 1, v - h:v + h + 1] = rotation.rot90(rgbd[..., u - h:u + h + 1, v - h:v + h + 1], 1)
    uv, q = torch.tensor([pick]), model.config.n_rotations // 4
    with torch.no_grad():
        A0, A1 = (model.logits(x, text, relevancy, uv)[..., 80:, :] for x in (rgbd, turned))
        K0, K1 = (model.kernel(x, text, uv) for x in (rgbd, turned))
    expect = torch.roll(A0, -q, 1)
    kernel_error = float((K1 - torch.roll(K0, -q, 1)).norm() / K0.norm())
    return float((A1 - expect).norm() / expect.norm()), kernel_error


@pytest.mark.parametrize("seed", [0, 1])
def test_place_module_pick_side_exact_quarter_turn(seed):
    torch.manual_seed(seed)
    model = PlaceModule(PlaceConfig())  # the default (trained) configuration, untrained weights
    logits_error, kernel_error = pick_side_module_error(model, seed)
    assert logits_error < 1e-4 and kernel_error < 1e-4


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("crop", [11, PlaceConfig.crop_size])
def test_place_module_check_rejects_crop_after_network(monkeypatch, seed, crop):
    monkeypatch.setattr(PlaceModule, "kernel", old_kernel)
    torch.manual_seed(seed)
    logits_error, kernel_error = pick_side_module_error(PlaceModule(PlaceConfig(crop_size=crop)), seed)
    # Both measures fail the thresholds the real design meets (1e-4), the kernel's by >= 20x. The
    # logits' margin shrinks with the crop (measured: 1.5e-3 at 11 cells, 1.7e-4 at 21, seed 1).
    assert logits_error > 1e-4 and kernel_error > 2e-3


# ---- Eq. 4 on a re-rendered scene: only the picked object turns ----------------------------------
def centred_features(top) -> torch.Tensor:
    """(1, 4, H, W) RGB-D minus the floor (per-channel median), heights in dm like the colours."""
    x = torch.from_numpy(top.rgbd()).permute(2, 0, 1).float()
    x[3] *= 10
    return (x - x.flatten(1).median(1).values[:, None, None])[None]


@pytest.mark.parametrize("seed", [10001, 10005])
def test_turning_only_the_picked_mug_rolls_the_exact_pick_head_and_the_oracle_label(env, seed):
    """The exact head: a steerable kernel made of the mug's own template, correlated with features
    that are rotation-equivariant by construction (the centred RGB-D), gated by a perfect R^pick
    (a disk about the mug, which turning the mug leaves unchanged). The scene is re-rendered with
    only the mug turned by q quarter turns about its origin."""
    import pybullet as p

    from gem_lite.perception.geometry import yaw_to_bin, yaw_to_quat
    from gem_lite.sim.oracle import oracle_action
    from gem_lite.sim.tasks.pick_object_part_in_box import MUG_SPAWN_RADIUS

    n, k = 16, 41
    model = PickModule(PickConfig(n_rotations=n, kernel_size=k, feature_channels=4, map_stride=1, unet_widths=(8, 8)))
    env.reset("pick-object-part-in-box-seen-colors", seed, "test")
    mug = env.task.goals[0].objects[0]
    pos, quat = p.getBasePositionAndOrientation(mug, physicsClientId=env.client)
    yaw = p.getEulerFromQuaternion(quat)[2]
    top = env.oracle_top_down()
    u, v = (int(a) for a in top.grid.xy_to_pix(pos[0], pos[1]))
    rows, cols = np.mgrid[0:top.grid.shape[0], 0:top.grid.shape[1]]
    relevancy = torch.from_numpy(np.hypot(rows - u, cols - v) * top.grid.pixel_size <= MUG_SPAWN_RADIUS + 0.01)
    template = F.pad(centred_features(top), (k // 2,) * 4)[..., u:u + k, v:v + k]
    stack = model.kappa.steer(template - template.mean((-1, -2), keepdim=True))
    results = []
    for q in range(4):
        p.resetBasePositionAndOrientation(mug, pos, yaw_to_quat(yaw + q * math.pi / 2), physicsClientId=env.client)
        top = env.oracle_top_down()
        with torch.no_grad():
            A = model.correlate(centred_features(top) * relevancy, stack)[0]
        uu, vv, i = decode_action(A)
        results.append((i, int(top.segmentation[uu, vv]) == mug, yaw_to_bin(oracle_action(env).pick.yaw, n)))
    bins, on_mug, labels = zip(*results)
    assert bins == (0, 4, 8, 12) and all(on_mug)
    assert [(b - labels[0]) % n for b in labels] == [0, 4, 8, 12]  # the oracle's pick angle turns with the mug
