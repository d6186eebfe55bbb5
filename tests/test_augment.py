"""SE(2) augmentation keeps labels, maps and relevancy consistent."""
import numpy as np
import pytest
import torch

from gem_lite.perception.geometry import DEFAULT_GRID
from gem_lite.sim.dataset import episode_dir, load_episodes
from gem_lite.sim.rollout import collect
from gem_lite.training.augment import SE2, TopDownSample, augment, random_se2, warp


def test_quarter_turn_is_exact_and_follows_world_yaw():
    img = torch.zeros(1, 1, 9, 9)
    img[0, 0, 4, 7] = 1.0  # 3 cells along +x (column) from the centre
    out = warp(img, SE2(np.pi / 2, (0.0, 0.0)))
    # World yaw +90 degrees turns +x into +y, i.e. down the rows: (row 7, column 4).
    assert out[0, 0, 7, 4] == pytest.approx(1.0, abs=1e-5) and out.sum() == pytest.approx(1.0, abs=1e-5)


def test_shift_moves_content_by_whole_cells():
    img = torch.zeros(1, 1, 10, 12)
    img[0, 0, 2, 3] = 1.0
    out = warp(img, SE2(0.0, (4.0, 5.0)))  # +4 columns, +5 rows
    assert out[0, 0, 7, 7] == pytest.approx(1.0, abs=1e-5)


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    root = tmp_path_factory.mktemp("aug")
    collect("put-block-in-bowl-seen-colors", "train", 1, root, progress=False)
    return load_episodes(episode_dir(root, "put-block-in-bowl-seen-colors", "train"))[0]


def test_augmentation_keeps_labels_on_the_same_object(episode):
    obs = episode.observation(0)
    action = episode.actions[0]
    pick_uv = np.array(DEFAULT_GRID.xy_to_pix(*action.pick.position[:2]))
    place_uv = np.array(DEFAULT_GRID.xy_to_pix(*action.place.position[:2]))
    seg = torch.from_numpy(obs.top_down.segmentation.astype(np.int64))
    picked, target = seg[tuple(pick_uv)].item(), seg[tuple(place_uv)].item()
    assert picked in episode.meta["pick_bodies"][0] and target in episode.meta["place_bodies"][0]
    rgbd = torch.from_numpy(obs.top_down.rgbd()).permute(2, 0, 1)
    relevancy = torch.stack([(seg == picked).float(), (seg == target).float()])  # ground-truth masks
    sample = TopDownSample(rgbd, relevancy, pick_uv, place_uv, action.pick.yaw,
                           action.place.yaw - action.pick.yaw, seg)
    rng = np.random.default_rng(0)
    for _ in range(10):
        g = random_se2(rng, max_shift=10)
        out = augment(sample, g)
        u, v = np.round(out.pick_uv).astype(int)
        pu, pv = np.round(out.place_uv).astype(int)
        if not (0 <= u < 320 and 0 <= v < 160 and 0 <= pu < 320 and 0 <= pv < 160):
            continue
        assert out.segmentation[u, v] == picked and out.segmentation[pu, pv] == target
        assert out.relevancy[0, u, v] > 0.5 and out.relevancy[1, pu, pv] > 0.5  # maps moved along
        assert out.place_delta == sample.place_delta
        assert np.isclose(np.cos(out.pick_yaw - sample.pick_yaw - g.theta), 1.0)
        # The block's top stays 4 cm high where the label lands.
        assert abs(out.rgbd[3, u, v].item() - 0.04) < 0.005


def test_examples_and_batches_from_demonstrations(episode):
    from gem_lite.clip.backends import load_backend
    from gem_lite.relevancy.extractor import RelevancyExtractor
    from gem_lite.training.data import examples_from_episodes, make_batch

    extractor = RelevancyExtractor(load_backend("tiny-sim", pretrained=False))
    examples = examples_from_episodes([episode], extractor, progress=False)
    assert len(examples) == len(episode)
    ex = examples[0]
    action = episode.actions[0]
    # Label round trip: the label cell's centre is within half a cell of the oracle's pick point.
    x, y = DEFAULT_GRID.pix_to_xy(*ex.sample.pick_uv)
    assert np.hypot(x - action.pick.position[0], y - action.pick.position[1]) <= 0.5 * np.sqrt(2) * 0.003125
    assert ex.sample.relevancy.shape == (2, 320, 160) and ex.text.shape[0] == 2
    batch = make_batch(examples * 3, np.random.default_rng(0))
    assert batch["rgbd"].shape == (3 * len(examples), 4, 320, 160)
    assert batch["pick_uv"].dtype == torch.long and batch["text"].shape[:2] == (3 * len(examples), 2)
    assert not torch.equal(batch["rgbd"][0], batch["rgbd"][len(examples)])  # each copy moved differently
    plain = make_batch(examples[:1])
    assert torch.equal(plain["rgbd"][0], ex.sample.rgbd)


def test_dense_grid_moves_with_the_full_resolution_maps():
    """The 1/4-resolution dense CLIP grid is warped by the same g (shift scaled): pooling the warped
    full-resolution image equals warping the pooled image, up to interpolation blur."""
    import torch.nn.functional as F

    rng = np.random.default_rng(1)
    img = torch.zeros(1, 320, 160)
    img[0, 100:140, 60:100] = 1.0  # a 40-cell square off-centre
    dense = F.avg_pool2d(img[None], 4)[0]
    sample = TopDownSample(img.repeat(4, 1, 1), img.repeat(2, 1, 1), np.array([120.0, 80.0]),
                           np.array([120.0, 80.0]), 0.0, 0.0, dense=dense)
    for _ in range(5):
        out = augment(sample, random_se2(rng, max_shift=30))
        expected = F.avg_pool2d(out.rgbd[:1][None], 4)[0]
        assert out.dense.shape == (1, 80, 40)
        assert (out.dense - expected).abs().mean() < 0.02
        overlap = (out.dense * expected).sum() / (expected * expected).sum()
        assert overlap > 0.9, overlap
