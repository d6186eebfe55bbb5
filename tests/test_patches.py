"""P and P^-1 (paper Eq. 1): identities checked against brute-force loops over the crop grid."""
import numpy as np
import pytest

from gem_lite.relevancy.patches import PatchGrid, coverage, needed_patches, patchify, unpatchify

SHAPES = [(320, 160, 32, 16), (240, 320, 24, 16), (100, 70, 32, 16), (64, 64, 32, 32), (50, 45, 9, 4)]


def brute_coverage(grid: PatchGrid) -> np.ndarray:
    cov = np.zeros(grid.image_shape, int)
    for r in grid.rows:
        for c in grid.cols:
            cov[r:r + grid.patch_size, c:c + grid.patch_size] += 1
    return cov


@pytest.mark.parametrize("strided", [False, True])
@pytest.mark.parametrize("h,w,p,s", SHAPES)
def test_patchify_crops_are_the_image_windows_and_cover_every_pixel(h, w, p, s, strided):
    rgba = np.random.default_rng(0).integers(0, 256, (h, w, 4), dtype=np.uint8)
    img = rgba[..., :3] if strided else np.ascontiguousarray(rgba[..., :3])  # strided: a rendered view's RGB
    crops, grid = patchify(img, p, s)
    m, n = grid.shape
    assert crops.shape == (m * n, p, p, 3)
    for k in [0, n - 1, m * n - 1, (m * n) // 2]:
        r, c = grid.rows[k // n], grid.cols[k % n]
        np.testing.assert_array_equal(crops[k], img[r:r + p, c:c + p])
    assert grid.rows[-1] + p == h and grid.cols[-1] + p == w  # last crop flush with the border
    assert brute_coverage(grid).min() >= 1
    np.testing.assert_array_equal(coverage(grid), brute_coverage(grid))


@pytest.mark.parametrize("mode", ["mean", "bilinear"])
@pytest.mark.parametrize("h,w,p,s", SHAPES)
def test_constant_scores_give_a_constant_map(h, w, p, s, mode):
    grid = PatchGrid.make((h, w), p, s)
    out = unpatchify(np.full(grid.shape, 0.37), grid, mode)
    assert out.shape == (h, w) and out.dtype == np.float32
    np.testing.assert_allclose(out, 0.37, atol=1e-6)


@pytest.mark.parametrize("h,w,p,s", SHAPES)
def test_mean_one_hot_patch_is_its_box_over_coverage(h, w, p, s):
    grid = PatchGrid.make((h, w), p, s)
    m, n = grid.shape
    cov = brute_coverage(grid)
    for k in [0, m * n - 1, (m * n) // 3]:
        scores = np.zeros(m * n)
        scores[k] = 1.0
        r, c = grid.rows[k // n], grid.cols[k % n]
        expected = np.zeros((h, w))
        expected[r:r + p, c:c + p] = 1.0 / cov[r:r + p, c:c + p]
        np.testing.assert_allclose(unpatchify(scores, grid, "mean"), expected, atol=1e-6)


def test_mean_is_the_average_of_covering_crops():
    rng = np.random.default_rng(1)
    grid = PatchGrid.make((60, 50), 16, 6)
    scores = rng.normal(size=grid.shape)
    total = np.zeros(grid.image_shape)
    for i, r in enumerate(grid.rows):
        for j, c in enumerate(grid.cols):
            total[r:r + 16, c:c + 16] += scores[i, j]
    np.testing.assert_allclose(unpatchify(scores, grid, "mean"), total / brute_coverage(grid), atol=1e-5)


def test_bilinear_interpolates_between_centres_and_replicates_the_border():
    grid = PatchGrid.make((41, 41), 9, 8)  # odd p: centres on whole pixels 4, 12, ..., 36
    m, n = grid.shape
    scores = np.arange(m)[:, None] * 1.0 + np.arange(n)[None, :] * 10.0  # a plane
    out = unpatchify(scores, grid, "bilinear")
    rows, cols = grid.rows + 4, grid.cols + 4
    np.testing.assert_allclose(out[np.ix_(rows, cols)], scores, atol=1e-5)  # exact at the centres
    np.testing.assert_allclose(out[8, 16], 0.5 + 15.0, atol=1e-5)  # half-way: the linear mean
    np.testing.assert_allclose(out[0, 0], scores[0, 0], atol=1e-5)  # border replicated
    np.testing.assert_allclose(out[40, 40], scores[-1, -1], atol=1e-5)


def test_bilinear_keeps_the_peak_at_the_best_crop_centre():
    grid = PatchGrid.make((320, 160), 32, 16)
    scores = np.zeros(grid.shape)
    scores[7, 3] = 1.0
    out = unpatchify(scores, grid, "bilinear")
    u, v = np.unravel_index(np.argmax(out), out.shape)
    cr, cc = grid.centres
    assert abs(u - cr[7]) <= 0.5 and abs(v - cc[3]) <= 0.5


@pytest.mark.parametrize("mode", ["mean", "bilinear"])
def test_skipped_crops_never_reach_used_pixels(mode):
    rng = np.random.default_rng(2)
    grid = PatchGrid.make((240, 320), 24, 16)
    used = np.zeros((240, 320), bool)
    used[130:200, 40:150] = rng.random((70, 110)) < 0.3
    need = needed_patches(grid, used, mode)
    assert 0 < need.sum() < need.size
    scores = rng.normal(size=grid.shape)
    perturbed = scores + np.where(need, 0.0, rng.normal(size=grid.shape) * 100)
    a, b = unpatchify(scores, grid, mode), unpatchify(perturbed, grid, mode)
    np.testing.assert_array_equal(a[used], b[used])  # exact: a skipped crop has weight 0 there
    # and no crop is encoded in vain: each needed one, alone, moves some used pixel
    for i, j in zip(*np.nonzero(need)):
        one_hot = np.zeros(grid.shape)
        one_hot[i, j] = 1.0
        assert unpatchify(one_hot, grid, mode)[used].max() > 0, (i, j)


def test_batched_queries_match_single_queries():
    grid = PatchGrid.make((64, 48), 16, 8)
    s = np.random.default_rng(3).normal(size=(3, *grid.shape))
    out = unpatchify(s, grid, "bilinear")
    assert out.shape == (3, 64, 48)
    np.testing.assert_allclose(out[1], unpatchify(s[1], grid, "bilinear"), atol=1e-6)


def test_bad_arguments_raise_clear_errors():
    with pytest.raises(ValueError, match="smaller than the patch size"):
        patchify(np.zeros((20, 40, 3), np.uint8), 32, 16)
    with pytest.raises(ValueError, match="unknown unpatchify mode"):
        unpatchify(np.zeros((2, 2)), PatchGrid.make((48, 48), 32, 16), "max")
    with pytest.raises(ValueError, match=r"\(H, W, C\)"):
        patchify(np.zeros((48, 48), np.uint8), 32, 16)
