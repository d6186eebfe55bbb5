"""Relevancy maps: multi-view geometry, Eqs. 1-3, fusion, the crop database, bad input.

Most tests use a painted-floor scene (flat coloured squares on a plane, rendered analytically for
the three realsense_rig() views) and a colour-counting fake CLIP, so the expected answers are known
without any learnt model. The last tests use the bundled tiny-sim checkpoint and the simulator
when they exist (skipped otherwise).
"""
import warnings

import numpy as np
import pytest

from gem_lite.perception.cameras import realsense_rig
from gem_lite.perception.geometry import DEFAULT_GRID
from gem_lite.perception.observation import CameraView, Observation
from gem_lite.relevancy.extractor import RelevancyConfig, RelevancyExtractor
from gem_lite.relevancy.multiview import fill_holes, fuse_views, lift_views, merged_index, project_top_down
from gem_lite.relevancy.textual import embed_images, normalize_map
from gem_lite.relevancy.visual import (CALIBRATION_KINDS, CALIBRATION_WRONG, CropDatabase, crop_at, fuse_relevancy,
                                       query_crop, retrieval_threshold)
from gem_lite.sim.colors import TRAIN_COLORS

FLOOR_Z = 0.01  # above the grid's z_min so float error never drops floor points
TABLE_RGB = (60, 60, 60)
COLOURS = {"red": (255, 0, 0), "green": (0, 255, 0), "blue": (0, 0, 255)}


# ---------------------------------------------------------------- a painted-floor scene ------------
def floor_points(cam):
    """(H, W, 3) world points where each pixel's ray meets the floor, and (H, W) depth (analytic)."""
    h, w = cam.image_size
    r, c = np.mgrid[0:h, 0:w]
    ray_cam = np.stack([(c - cam.cx) / cam.fx, (r - cam.cy) / cam.fy, np.ones((h, w))], -1)  # z_cam = 1
    ray = ray_cam @ cam.rotation.T
    t = (FLOOR_Z - cam.position[2]) / ray[..., 2]  # depth along the optical axis, since z_cam = 1
    return np.asarray(cam.position) + t[..., None] * ray, t


def paint(xy, squares):
    """RGB of floor points: squares = [(colour, (x, y), half side m)], table grey elsewhere."""
    rgb = np.empty(xy.shape[:-1] + (3,), np.uint8)
    rgb[:] = TABLE_RGB
    for colour, (x, y), half in squares:
        inside = (np.abs(xy[..., 0] - x) < half) & (np.abs(xy[..., 1] - y) < half)
        rgb[inside] = COLOURS[colour]
    return rgb


SQUARES = [("red", (0.40, -0.25), 0.03), ("blue", (0.62, 0.20), 0.05), ("green", (0.50, 0.05), 0.03)]


def make_obs(squares=SQUARES, size=(240, 320)):
    views = []
    for cam in realsense_rig(size):
        pts, depth = floor_points(cam)
        seg = np.full(depth.shape, -1, np.int32)
        views.append(CameraView(cam, paint(pts, squares), depth.astype(np.float32), seg))
    return Observation.from_views(tuple(views))


@pytest.fixture(scope="module")
def obs():
    return make_obs()


def square_mask(grid, centre, half):
    u, v = np.mgrid[0:grid.shape[0], 0:grid.shape[1]]
    x, y = grid.pix_to_xy(u, v)
    return (np.abs(x - centre[0]) < half) & (np.abs(y - centre[1]) < half)


# ---------------------------------------------------------------- a fake CLIP ----------------------
class ColourCLIP:
    """Embeds a crop as its fraction of red / green / blue / other pixels; a phrase by its colour word."""

    name, embed_dim, image_size, device, logit_scale = "colour-fake", 4, 32, "cpu", 100.0
    known_words = frozenset({"red", "green", "blue", "block", "bowl", "a", "the"})

    def __init__(self):
        self.image_calls = 0

    def encode_images(self, images):
        self.image_calls += 1
        x = np.asarray(images, np.int32)
        feats = [np.all(np.abs(x - np.array(c)) < 30, -1).mean((1, 2)) for c in COLOURS.values()]
        e = np.stack(feats + [0.3 * np.ones(len(x))], 1)
        return e / np.linalg.norm(e, axis=1, keepdims=True)

    def encode_text(self, texts):
        rows = [[float(c in t.split()) for c in COLOURS] + [0.3] for t in texts]
        e = np.asarray(rows, np.float32)
        return e / np.linalg.norm(e, axis=1, keepdims=True)

    def unknown_words(self, text):
        return [w for w in text.lower().split() if w not in self.known_words]


# ---------------------------------------------------------------- geometry -------------------------
@pytest.mark.parametrize("merge", ["mean", "highest"])
def test_fused_views_put_each_value_at_its_world_position(obs, merge):
    # Per-view value = the world x of the pixel (computed analytically, not by backproject).
    values = [floor_points(v.camera)[0][..., 0].astype(np.float32) for v in obs.views]
    top = fuse_views(obs, values, merge)
    grid = obs.top_down.grid
    u, v = np.mgrid[0:grid.shape[0], 0:grid.shape[1]]
    x, _ = grid.pix_to_xy(u, v)
    seen = np.isfinite(top)
    assert seen.mean() > 0.85
    err = np.abs(top[seen] - x[seen])
    # A cell holds one of its own points (error < half a cell) or, where perception filled a
    # one-cell gap between a view's rays, a point of an 8-neighbour (error < 1.5 cells).
    assert np.mean(err <= grid.pixel_size / 2 + 1e-4) > 0.8
    assert err.max() <= 1.5 * grid.pixel_size + 1e-4


def test_literal_point_cloud_projection_equals_highest_merge(obs):
    values = [np.random.default_rng(i).random(v.depth.shape).astype(np.float32) for i, v in enumerate(obs.views)]
    pts, vals = lift_views(obs.views, values)
    assert pts.shape == (sum(v.depth.size for v in obs.views), 3)
    a = project_top_down(pts, vals, obs.top_down.grid)
    b = fuse_views(obs, values, "highest")
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a[np.isfinite(a)], b[np.isfinite(b)])
    index = merged_index(obs)  # what the extractor computes once per observation
    assert index.shape == obs.top_down.grid.shape and index.max() < len(vals)
    np.testing.assert_array_equal(fuse_views(obs, values, "highest", index=index), b)


def test_missing_depth_is_a_clear_error(obs):
    views = list(obs.views)
    views[1] = CameraView(views[1].camera, views[1].rgb, None)
    broken = Observation(tuple(views), obs.top_down, obs.view_indices)
    ex = RelevancyExtractor(ColourCLIP(), RelevancyConfig(multi_view=True))
    with pytest.raises(ValueError, match="'left' has no depth image"):
        ex.maps(broken, "red block", "blue bowl")
    single = RelevancyExtractor(ColourCLIP(), RelevancyConfig(multi_view=False))
    assert single.maps(broken, "red block", "blue bowl").pick.fused.shape == DEFAULT_GRID.shape


# ---------------------------------------------------------------- Eq. 1 and normalisation ----------
def test_fill_holes_closes_pinholes_and_keeps_seen_cells():
    top = np.arange(30, dtype=np.float32).reshape(5, 6)
    holed = top.copy()
    holed[2, 3] = holed[0, 0] = np.nan
    filled = fill_holes(holed, 1)
    np.testing.assert_allclose(filled[2, 3], top[1:4, 2:5].sum() / 8 - top[2, 3] / 8)  # mean of 8 neighbours
    np.testing.assert_allclose(filled[0, 0], (top[0, 1] + top[1, 0] + top[1, 1]) / 3)
    seen = ~np.isnan(holed)
    np.testing.assert_array_equal(filled[seen], top[seen])
    assert np.isnan(fill_holes(np.full((3, 3), np.nan), 2)).all()  # nothing to fill from


def test_normalisation_is_safe_on_constant_and_invalid_maps():
    np.testing.assert_array_equal(normalize_map(np.full((4, 5), 0.3)), np.ones((4, 5)))
    raw = np.array([[np.nan, 1.0], [3.0, 2.0]])
    np.testing.assert_allclose(normalize_map(raw), [[0.0, 0.0], [1.0, 0.5]])
    assert not np.isnan(normalize_map(np.full((3, 3), np.nan))).any()


@pytest.mark.parametrize("multi_view", [True, False])
@pytest.mark.parametrize("mode", ["mean", "bilinear"])
def test_textual_argmax_lies_on_the_named_square(obs, multi_view, mode):
    cfg = RelevancyConfig(multi_view=multi_view, unpatchify=mode, view_patch_size=16, view_stride=8)
    maps = RelevancyExtractor(ColourCLIP(), cfg).maps(obs, "red block", "blue bowl")
    grid = obs.top_down.grid
    for pm, (_, centre, half) in [(maps.pick, SQUARES[0]), (maps.place, SQUARES[1])]:
        assert pm.fused.shape == grid.shape and pm.fused.dtype == np.float32
        assert pm.fused.min() >= 0 and pm.fused.max() <= 1 and pm.visual is None
        u, v = np.unravel_index(np.argmax(pm.fused), grid.shape)
        # bilinear keeps the peak on the object; the mean fold may drift by up to one stride
        margin = 0.01 if mode == "bilinear" else 16 * grid.pixel_size
        assert square_mask(grid, centre, half + margin)[u, v], (pm.phrase, u, v)


def test_patch_embeddings_are_cached_per_observation(obs):
    backend = ColourCLIP()
    ex = RelevancyExtractor(backend, RelevancyConfig(multi_view=True))
    ex.maps(obs, "red block", "blue bowl")
    calls = backend.image_calls
    ex.maps(obs, "green block", "red bowl")
    assert calls > 0 and backend.image_calls == calls
    feats = ex.patch_features(obs)
    # (D, m, n) at p = 24, s = 16 on the 320 x 160 grid: ceil((320 - 24) / 16) + 1 = 20 by ceil(136 / 16) + 1 = 10
    assert feats.shape == (4, 20, 10)
    ex.maps(make_obs(), "red block", "blue bowl")  # another observation is encoded again
    assert backend.image_calls > calls


class RecordingCLIP(ColourCLIP):
    """ColourCLIP that keeps every crop it was asked to encode."""

    def __init__(self):
        super().__init__()
        self.seen = []

    def encode_images(self, images):
        self.seen.extend(np.asarray(images))
        return super().encode_images(images)


def test_identical_crops_are_encoded_once_and_share_the_embedding_they_would_get_alone():
    image = np.full((64, 80, 3), TABLE_RGB, np.uint8)  # a plain table with a red and a blue square
    image[10:22, 14:26] = COLOURS["red"]
    image[40:52, 50:60] = COLOURS["blue"]
    p, s = 16, 8
    windows = [image[r:r + p, c:c + p] for r in range(0, 64 - p + 1, s) for c in range(0, 80 - p + 1, s)]
    distinct = {w.tobytes() for w in windows}
    assert len(distinct) < len(windows)  # the plain table repeats: the check below is not trivial
    backend = RecordingCLIP()
    emb = embed_images(backend, [image, image], p, s, batch_size=7)  # the second image repeats every crop
    assert len(backend.seen) == len(distinct) == len({c.tobytes() for c in backend.seen})
    alone = RecordingCLIP()
    for e in emb:
        flat = e.embeddings.reshape(len(windows), -1)
        for w, row in zip(windows, flat):
            np.testing.assert_allclose(row, alone.encode_images(w[None])[0], atol=1e-6)


def test_within_an_episode_a_crop_met_before_is_not_encoded_again(obs):
    moved = make_obs([SQUARES[0], ("blue", (0.55, 0.25), 0.05), SQUARES[2]])  # the next step: the bowl moved
    backend = RecordingCLIP()
    ex = RelevancyExtractor(backend, RelevancyConfig())
    with ex.episode():
        ex.maps(obs, "red block", "blue bowl")
        ex.patch_features(obs)
        first = {c.tobytes() for c in backend.seen}
        n_first = len(backend.seen)
        maps = ex.maps(moved, "red block", "blue bowl")
        features = ex.patch_features(moved)
    later = backend.seen[n_first:]
    fresh_backend = RecordingCLIP()
    fresh = RelevancyExtractor(fresh_backend, RelevancyConfig())
    expected, expected_features = fresh.maps(moved, "red block", "blue bowl"), fresh.patch_features(moved)
    assert 0 < len(later) < len(fresh_backend.seen)  # the table and the squares that stayed are reused
    assert not first & {c.tobytes() for c in later}  # nothing met in the first step is encoded again
    np.testing.assert_array_equal(maps.stack(), expected.stack())
    np.testing.assert_array_equal(features, expected_features)
    n_episode = len(backend.seen)
    ex.maps(make_obs(), "red block", "blue bowl")  # after the episode: the first step's pixels are encoded anew
    assert len(backend.seen) > n_episode


def test_unknown_words_warn_but_return_a_map(obs):
    ex = RelevancyExtractor(ColourCLIP(), RelevancyConfig(multi_view=False))
    with pytest.warns(UserWarning, match=r"does not know the word\(s\) \['banana'\]"):
        maps = ex.maps(obs, "banana", "blue bowl")
    assert np.isfinite(maps.pick.fused).all()
    with pytest.warns(UserWarning, match="banana"):  # cached phrase: still warns
        ex.maps(obs, "banana", "blue bowl")


def test_empty_phrase_or_instruction_raises(obs):
    ex = RelevancyExtractor(ColourCLIP(), RelevancyConfig(multi_view=False))
    with pytest.raises(ValueError, match="empty phrase"):
        ex.maps(obs, "", "blue bowl")
    with pytest.raises(ValueError, match="empty instruction"):
        ex.maps_for_instruction(obs, "  ")
    maps = ex.maps_for_instruction(obs, "put the red blocks in a blue bowl")
    assert (maps.pick.phrase, maps.place.phrase) == ("red block", "blue bowl")


# ---------------------------------------------------------------- Eqs. 2-3 and fusion --------------
def colour_database(backend, obs):
    db = CropDatabase(backend.name, backend.embed_dim, crop_size=32)
    grid = obs.top_down.grid
    events = [(grid.xy_to_pix(*centre), f"{colour} block") for colour, centre, _ in SQUARES[:2]]
    db.add_events(backend, obs.top_down.colormap, events, {"seed": 0, "step": 0})
    return db


def test_crop_at_is_centred_and_replicates_edges():
    img = np.arange(10 * 12 * 3, dtype=np.uint8).reshape(10, 12, 3)
    np.testing.assert_array_equal(crop_at(img, (5, 6), 4), img[3:7, 4:8])
    corner = crop_at(img, (0, 0), 4)
    assert corner.shape == (4, 4, 3)
    np.testing.assert_array_equal(corner[0, 0], img[0, 0])


def test_retrieval_is_top1_and_rejects_unmatched_phrases(obs):
    backend = ColourCLIP()
    db = colour_database(backend, obs)
    emb = backend.encode_text(["red block", "blue block", "green block"])
    assert query_crop(db, emb[0], 0.97).phrase == "red block"
    assert query_crop(db, emb[1], 0.97).index == 1
    assert query_crop(db, emb[2], 0.97) is None  # green was never demonstrated
    assert query_crop(CropDatabase("colour-fake", 4, 32), emb[0], 0.0) is None  # empty database


def test_fusion_equals_textual_map_when_retrieval_misses(obs):
    backend = ColourCLIP()
    ex = RelevancyExtractor(backend, RelevancyConfig(multi_view=False), colour_database(backend, obs))
    maps = ex.maps(obs, "green block", "red block")
    assert maps.pick.visual is None and maps.pick.retrieval is None
    np.testing.assert_array_equal(maps.pick.fused, maps.pick.textual)
    hit = maps.place  # "red block" is in the database
    assert hit.retrieval.phrase == "red block" and hit.visual is not None
    np.testing.assert_allclose(hit.fused, 0.8 * hit.textual + 0.2 * hit.visual, atol=1e-6)
    u, v = np.unravel_index(np.argmax(hit.visual), hit.visual.shape)
    assert square_mask(obs.top_down.grid, SQUARES[0][1], SQUARES[0][2] + 0.01)[u, v]


def test_database_from_stored_episodes_keeps_each_event_crop(obs):
    from types import SimpleNamespace

    from gem_lite.relevancy.visual import database_from_episodes
    from gem_lite.perception.action import Action, Pose

    grid = obs.top_down.grid
    (_, red_xy, _), (_, blue_xy, _) = SQUARES[:2]
    episode = SimpleNamespace(  # duck-typed gem_lite.sim.dataset.Episode
        seed=4, actions=[Action(Pose((*red_xy, 0.02)), Pose((*blue_xy, 0.05)))],
        arrays={"colormap": obs.top_down.colormap[None]},
        meta={"grid": {"bounds": [list(b) for b in grid.bounds], "pixel_size": grid.pixel_size},
              "instructions": ["put the red blocks in a blue bowl"]})
    db = database_from_episodes(ColourCLIP(), [episode])
    assert db.phrases == ["red block", "blue bowl"]
    assert db.sources == [{"seed": 4, "step": 0, "event": 0}, {"seed": 4, "step": 0, "event": 1}]
    np.testing.assert_array_equal(db.crops[0], crop_at(obs.top_down.colormap, grid.xy_to_pix(*red_xy), 32))
    assert (db.crops[0] == COLOURS["red"]).all(-1).mean() > 0.3  # the crop shows the red square


def test_fuse_relevancy_checks_its_ratio():
    with pytest.raises(ValueError, match="text_visual_ratio"):
        fuse_relevancy(np.zeros((2, 2)), np.zeros((2, 2)), 1.5)


def test_database_round_trips_and_refuses_another_backend(obs, tmp_path):
    backend = ColourCLIP()
    db = colour_database(backend, obs)
    db.save(tmp_path / "crops")
    assert (tmp_path / "crops.npz").exists() and (tmp_path / "crops.json").exists()
    back = CropDatabase.load(tmp_path / "crops", backend)
    assert back.phrases == db.phrases and back.sources == db.sources
    np.testing.assert_array_equal(back.crops, db.crops)
    np.testing.assert_allclose(back.image_embeddings, db.image_embeddings)

    class Other(ColourCLIP):
        name = "other-clip"

    with pytest.raises(ValueError, match="not comparable"):
        CropDatabase.load(tmp_path / "crops", Other())
    with pytest.raises(ValueError, match="crop database built with"):
        RelevancyExtractor(Other(), database=db)


# ---------------------------------------------------------------- with the bundled tiny-sims -------
BUNDLED = pytest.mark.parametrize("name", ["tiny-sim", "tiny-sim-v3"])  # the first one and the default


def _tiny_sim(name: str = "tiny-sim"):
    from gem_lite.clip.backends import BACKENDS, load_backend

    if not BACKENDS[name].checkpoint.exists():
        pytest.skip(f"no {name} checkpoint at {BACKENDS[name].checkpoint} (run `gem-lite clip-pretrain --model {name}`)")
    import torch

    torch.set_num_threads(1)
    return load_backend(name, device="cpu")


@BUNDLED
def test_tiny_sim_retrieval_top1_and_rejection(name):
    backend = _tiny_sim(name)
    keys = [f"{c} {o}" for c in TRAIN_COLORS for o in CALIBRATION_KINDS]
    db = CropDatabase(backend.name, backend.embed_dim, 32)
    db.add(backend, np.zeros((len(keys), 32, 32, 3), np.uint8), keys)
    tau = retrieval_threshold(backend)
    queries = keys + [f"the {k}" for k in keys]
    emb = backend.encode_text(queries).numpy()
    got = [query_crop(db, e, tau) for e in emb]
    assert [g.phrase if g else None for g in got] == keys + keys  # exact and paraphrased keys
    rejected = list(CALIBRATION_WRONG)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for phrase, e in zip(rejected, backend.encode_text(rejected).numpy()):
            assert query_crop(db, e, tau) is None, phrase


@BUNDLED
def test_tiny_sim_fused_multiview_argmax_on_named_object(env, name):
    """Goal >= 85 % of (scene, phrase) maps; asserted at 75 % (20 maps: +-9 points of binomial noise)."""
    backend = _tiny_sim(name)
    from gem_lite.relevancy.language import parse_instruction
    from gem_lite.relevancy.metrics import argmax_on_target
    from gem_lite.sim.seeds import split_seeds

    ex = RelevancyExtractor(backend, RelevancyConfig())
    hits = []
    for seed in split_seeds("test", 10):
        obs, info = env.reset("put-block-in-bowl-seen-colors", seed, "test")
        goals = parse_instruction(info["instruction"])
        maps = ex.maps(obs, goals.pick, goals.place)
        seg = obs.top_down.segmentation
        hits.append(argmax_on_target(maps.pick.fused, seg, info["pick_bodies"])[1])
        hits.append(argmax_on_target(maps.place.fused, seg, info["place_bodies"])[1])
    assert np.mean(hits) >= 0.75, hits


def test_tiny_sim_maps_within_an_episode_match_a_fresh_extractor(env):
    """The crops the later step shares with the first are taken from the episode's cache; the maps
    may differ only by the image tower's rounding at another batch size (measured: not at all)."""
    from gem_lite.sim.rollout import Oracle, run_episode

    backend = _tiny_sim("tiny-sim-v3")
    record = run_episode(env, Oracle(env), "put-block-in-bowl-seen-colors", 1, "val", keep_observations=True)
    first, later = record.observations[0], record.observations[1]
    encoded = []  # crops the image tower is asked for, per call
    tower = backend.encode_images
    backend.encode_images = lambda crops: encoded.append(len(crops)) or tower(crops)
    try:
        ex = RelevancyExtractor(backend, RelevancyConfig())
        with ex.episode():
            ex.maps(first, "red block", "blue bowl")
            n_first = len(encoded)
            within = ex.maps(later, "red block", "blue bowl").stack()
        n_within = sum(encoded[n_first:])
        del encoded[:]
        fresh = RelevancyExtractor(backend, RelevancyConfig()).maps(later, "red block", "blue bowl").stack()
    finally:
        del backend.encode_images
    assert 0 < n_within < sum(encoded)  # the later step reused the crops it shares with the first
    np.testing.assert_allclose(within, fresh, atol=1e-6)
    assert [np.argmax(m) for m in within] == [np.argmax(m) for m in fresh]


def test_view_subset_uses_only_the_named_views(obs):
    backend = ColourCLIP()
    ex = RelevancyExtractor(backend, RelevancyConfig(view_names=("front",)))
    maps = ex.maps(obs, "red block", "blue bowl")
    assert [v.camera.name for v in ex.patch_embeddings(obs).view_obs.views] == ["front"]
    assert len(ex.patch_embeddings(obs).views) == 1 and maps.pick.fused.shape == obs.top_down.grid.shape
    with pytest.raises(ValueError, match=r"views \['top'\] not in the observation"):
        RelevancyExtractor(backend, RelevancyConfig(view_names=("top",))).maps(obs, "red block", "blue bowl")


def test_smoothing_moves_an_off_centre_peak_to_the_mass_and_keeps_nan():
    from gem_lite.relevancy.textual import smooth_map

    raw = np.zeros((40, 30), np.float32)
    raw[10:21, 10:21] = 0.9  # an object's plateau...
    raw[10, 10] = 1.0  # ...with its raw peak on a corner
    raw[0, 0] = np.nan
    out = smooth_map(raw, 3.0)
    assert np.unravel_index(np.nanargmax(out), out.shape) == (15, 15)  # the plateau's centre
    assert np.isnan(out[0, 0]) and np.isfinite(out[1:, 1:]).all()
    np.testing.assert_allclose(smooth_map(np.full((8, 9), 0.4), 2.0), 0.4, atol=1e-6)  # constant stays


def test_peak_cosine_keeps_the_scale_the_normalised_map_hides():
    """With the colour fake, crops over the red square score near cos = 1 against "red block" (less the
    spread of P^-1); in a scene with no green, "green block" scores at most 0.3 / 1.044 = 0.29 on any crop
    (the table's own embedding); yet both [0, 1] maps peak at 1."""
    scene = make_obs(squares=SQUARES[:2])  # red and blue only
    ex = RelevancyExtractor(ColourCLIP(), RelevancyConfig(multi_view=False))
    named, nothing = ex.phrase_maps(scene, "red block"), ex.phrase_maps(scene, "green block")
    assert named.textual.max() == pytest.approx(1.0) and nothing.textual.max() == pytest.approx(1.0)
    assert named.peak_cosine > 0.6 and nothing.peak_cosine < 0.29
