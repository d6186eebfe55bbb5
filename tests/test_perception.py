"""Grid conventions, back-projection and fusion, checked against independent geometry."""
import numpy as np
import pytest

from gem_lite.perception.cameras import backproject, quat_to_matrix, realsense_rig
from gem_lite.perception.fusion import fill_holes, fuse_heights_and_colours, top_down_index
from gem_lite.perception.geometry import DEFAULT_GRID, bin_to_yaw, quat_to_yaw, yaw_to_bin, yaw_to_quat


def test_grid_shape_and_round_trip():
    assert DEFAULT_GRID.shape == (320, 160)  # rows along y (1.0 m), columns along x (0.5 m)
    rng = np.random.default_rng(0)
    u, v = rng.integers(0, 320, 100), rng.integers(0, 160, 100)
    x, y = DEFAULT_GRID.pix_to_xy(u, v)
    assert np.all((0.25 < x) & (x < 0.75) & (-0.5 < y) & (y < 0.5))
    u2, v2 = DEFAULT_GRID.xy_to_pix(x, y)
    assert np.array_equal(u, u2) and np.array_equal(v, v2)
    # A known corner cell: row 0, column 0 is the cell centred half a pixel inside (x_min, y_min).
    assert np.allclose(DEFAULT_GRID.pix_to_xy(0, 0), (0.25 + 0.0015625, -0.5 + 0.0015625))


@pytest.mark.parametrize("n", [4, 36, 72])
def test_rotation_bins(n):
    for i in range(n):
        assert yaw_to_bin(bin_to_yaw(i, n), n) == i
    assert yaw_to_bin(-2 * np.pi / n, n) == n - 1  # negative yaw wraps
    assert np.isclose(bin_to_yaw(n // 4, n), np.pi / 2)


def test_quaternion_yaw_round_trip():
    for yaw in np.linspace(-3, 3, 13):
        assert np.isclose(quat_to_yaw(yaw_to_quat(yaw)), yaw)
        R = quat_to_matrix(yaw_to_quat(yaw))
        assert np.allclose(R[:2, :2], [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])


def test_backproject_inverts_pinhole_projection():
    cam = realsense_rig((240, 320))[0]
    rng = np.random.default_rng(1)
    depth = rng.uniform(0.5, 2.0, (240, 320)).astype(np.float32)
    pts = backproject(depth, cam)
    # Project back with the pinhole model written out independently.
    p_cam = (pts.reshape(-1, 3) - np.asarray(cam.position)) @ cam.rotation
    cols = p_cam[:, 0] / p_cam[:, 2] * cam.fx + cam.cx
    rows = p_cam[:, 1] / p_cam[:, 2] * cam.fy + cam.cy
    r, c = np.mgrid[0:240, 0:320]
    assert np.allclose(cols, c.ravel(), atol=1e-3) and np.allclose(rows, r.ravel(), atol=1e-3)
    assert np.allclose(p_cam[:, 2], depth.ravel(), atol=1e-5)


def test_rig_intrinsics_scale_with_size():
    fast, faithful = realsense_rig((240, 320)), realsense_rig((480, 640))
    for a, b in zip(fast, faithful):
        assert a.fx * 2 == b.fx == 450 and a.cx * 2 == b.cx == 320 and a.cy * 2 == b.cy == 240
        # Optical axes point down at the table (the benchmark's 45-50 degree views).
        assert a.rotation[2, 2] < -0.7


def test_top_down_index_keeps_the_highest_point():
    pts = np.array([[0.30, 0.0, 0.01], [0.30, 0.0, 0.05], [0.30, 0.0, 0.02],  # same cell
                    [0.60, 0.2, 0.10], [0.60, 0.2, 0.50]])  # second is above the z cap
    index = top_down_index(pts, fill=0)
    u, v = DEFAULT_GRID.xy_to_pix(0.30, 0.0)
    assert index[u, v] == 1
    u, v = DEFAULT_GRID.xy_to_pix(0.60, 0.2)
    assert index[u, v] == 3
    assert (index >= 0).sum() == 2


def test_fill_holes_takes_the_highest_neighbour():
    index = -np.ones((3, 3), dtype=np.int64)
    index[0, 0], index[2, 2] = 0, 1
    z = np.array([0.1, 0.2])
    filled = fill_holes(index, z, rounds=1)
    assert filled[1, 1] == 1 and filled[0, 1] == 0 and filled[0, 0] == 0
    assert fill_holes(index, z, rounds=0) is index


def test_fusion_max_height_mean_colour():
    h1, h2 = np.array([[0.1, 0.0]]), np.array([[0.3, 0.2]])
    c1 = np.array([[[100, 0, 0], [0, 0, 0]]], dtype=np.uint8)
    c2 = np.array([[[200, 50, 0], [10, 20, 30]]], dtype=np.uint8)
    seen1, seen2 = np.array([[True, False]]), np.array([[True, True]])
    height, colour, best = fuse_heights_and_colours([h1, h2], [c1, c2], [seen1, seen2])
    assert np.allclose(height, [[0.3, 0.2]])
    assert np.array_equal(colour, [[[150, 25, 0], [10, 20, 30]]])  # the unseen view does not dilute
    assert np.array_equal(best, [[1, 1]])
