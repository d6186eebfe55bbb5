"""GEM pick/place modules, ablations, baselines, configs and action conventions (small sizes, CPU)."""
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from gem_lite.models import (Ablation, BaselineConfig, CLIPortPick, CLIPortPlace, PickConfig, PickModule,
                             PlaceConfig, PlaceModule, TransporterLanPick, TransporterLanPlace, action_index,
                             action_map_loss, decode_action, maps_to_action, pick_pose, place_pose, pose_to_action)
from gem_lite.models.core import to_action_grid
from gem_lite.perception.geometry import DEFAULT_GRID, Grid

torch.set_num_threads(2)
H, W, D = 32, 16, 128
SMALL = dict(unet_widths=(8, 8), n_rotations=8)


def inputs(B: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    rgbd = torch.rand(B, 4, H, W, generator=g)
    text = F.normalize(torch.randn(B, D, generator=g), dim=-1)
    relevancy = torch.rand(B, H, W, generator=g)
    pick_uv = torch.stack([torch.randint(0, H, (B,), generator=g), torch.randint(0, W, (B,), generator=g)], 1)
    return rgbd, text, relevancy, pick_uv


def models(ablation: Ablation = Ablation()):
    torch.manual_seed(0)
    return (PickModule(PickConfig(kernel_size=5, ablation=ablation, **SMALL)),
            PlaceModule(PlaceConfig(crop_size=5, ablation=ablation, **SMALL)))


@pytest.mark.parametrize("B", [1, 3])
def test_output_shapes_for_any_batch(B):
    pick, place = models()
    rgbd, text, rel, uv = inputs(B)
    assert pick(rgbd, text, rel).shape == (B, 8, H, W)
    assert place(rgbd, text, rel, uv).shape == (B, 8, H, W)


def test_samples_in_a_batch_do_not_mix():
    # Grouped convolution must keep each sample with its own kernels: batch of 3 == 3 batches of 1.
    pick, place = models()
    rgbd, text, rel, uv = inputs(3)
    with torch.no_grad():
        full_p, full_q = pick(rgbd, text, rel), place(rgbd, text, rel, uv)
        for b in range(3):
            s = slice(b, b + 1)
            assert torch.allclose(full_p[s], pick(rgbd[s], text[s], rel[s]), atol=1e-5)
            assert torch.allclose(full_q[s], place(rgbd[s], text[s], rel[s], uv[s]), atol=1e-5)


def test_gradients_reach_every_parameter():
    # Through the training path: native logits and action_map_loss.
    pick, place = models()
    rgbd, text, rel, uv = inputs(2)
    bins = torch.tensor([5, 2])
    loss = (action_map_loss(pick.logits(rgbd, text, rel), uv, bins, 2)
            + action_map_loss(place.logits(rgbd, text, rel, uv), uv.flip(0), bins, 2))
    loss.backward()
    for name, p in list(pick.named_parameters()) + list(place.named_parameters()):
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_bad_inputs_raise_clear_errors():
    pick, place = models()
    rgbd, text, rel, uv = inputs(2)
    with pytest.raises(ValueError, match=r"\(B, 4, H, W\)"):
        pick(rgbd[:, :3], text, rel)
    with pytest.raises(ValueError, match="text_dim"):
        pick(rgbd, text[:, :64], rel)
    with pytest.raises(ValueError, match="relevancy must be"):
        pick(rgbd, text, rel[:, :-1])
    with pytest.raises(ValueError, match="no_relevancy"):
        pick(rgbd, text, None)
    with pytest.raises(ValueError, match="multiples of"):
        pick(rgbd[..., :15], text, rel[..., :15])
    with pytest.raises(ValueError, match="centres must be"):
        place(rgbd, text, rel, torch.tensor([[0, 0], [H, 0]]))
    with pytest.raises(ValueError, match="odd"):
        PlaceModule(PlaceConfig(crop_size=6))
    with pytest.raises(ValueError, match="multiple of 4"):
        PickModule(PickConfig(n_rotations=30))


def test_config_from_dict_is_strict_and_round_trips():
    cfg = PickConfig.from_dict({"n_rotations": 12, "unet_widths": [8, 16], "ablation": {"no_relevancy": True}})
    assert cfg.n_rotations == 12 and cfg.unet_widths == (8, 16) and cfg.ablation.no_relevancy
    assert PickConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="n_rotation"):
        PickConfig.from_dict({"n_rotation": 12})
    with pytest.raises(ValueError, match="no_steerable"):
        Ablation.from_dict({"no_steerable": True})


def test_relevancy_gates_the_map_unless_ablated():
    rgbd, text, rel, _ = inputs(1)
    pick, _ = models()
    with torch.no_grad():
        zero = pick(rgbd, text, torch.zeros_like(rel))
        assert zero.abs().max() == 0  # phi = A * R is zero everywhere, so is the correlation
        ablated, _ = models(Ablation(no_relevancy=True))
        assert torch.equal(ablated(rgbd, text, rel), ablated(rgbd, text, torch.zeros_like(rel)))


def test_kernel_ablations():
    rgbd, text, _, uv = inputs(2)
    with torch.no_grad():
        for ablation, pick_steered, place_steered in ((Ablation(), True, True),  # control: both turn
                                                      (Ablation(no_steerable_kernel=True), False, False),
                                                      (Ablation(no_steerable_pick_kernel=True), False, True)):
            pick, place = models(ablation)
            for stack, steered in ((pick.kernel(text), pick_steered), (place.kernel(rgbd, text, uv), place_steered)):
                assert torch.equal(stack[:, 0], stack[:, 3]) != steered, ablation  # n unrotated copies or not
    static, _ = models(Ablation(no_language_kernel=True))
    k = static.kernel(text)
    assert torch.equal(k[0], k[1])  # the same kernel whatever the instruction
    assert not torch.allclose(k[0, 0], k[0, 1])  # but still rotated
    full, _ = models()
    assert not torch.allclose(full.kernel(text)[0], full.kernel(text)[1])


def test_relevancy_switches_name_their_inputs():
    assert Ablation(no_multiview_relevancy=True).relevancy_views == "single"
    assert Ablation().relevancy_views == "multi"
    assert not Ablation(no_visual_relevancy=True).use_visual_relevancy


def test_decode_action_finds_the_hot_cell():
    logits = torch.zeros(2, 8, H, W)
    logits[0, 5, 20, 3] = 1
    logits[1, 2, 7, 11] = 1
    u, v, i = decode_action(logits)
    assert u.tolist() == [20, 7] and v.tolist() == [3, 11] and i.tolist() == [5, 2]
    assert decode_action(logits[0]) == (20, 3, 5)
    flat = logits.flatten(1).argmax(1)
    assert action_index(u, v, i, 8, (H, W)).tolist() == flat.tolist()


def test_argmax_to_world_pose_and_back():
    # Cell (u=20, v=3, bin 5 of 8) on the default grid: x from the column, y from the row,
    # yaw 5 * 45 deg; the place bin is the yaw added to the pick yaw.
    grid, n = DEFAULT_GRID, 8
    heightmap = np.zeros(grid.shape)
    heightmap[20, 3] = 0.04
    xyz, yaw = pick_pose(20, 3, 5, heightmap, n, grid)
    assert xyz == pytest.approx([0.25 + 3.5 * 0.003125, -0.5 + 20.5 * 0.003125, 0.04])
    assert yaw == pytest.approx(math.radians(225))
    assert pose_to_action(xyz, yaw, n, grid) == (20, 3, 5)
    place_xyz, place_yaw = place_pose(100, 150, 3, heightmap, n, yaw, grid)
    assert place_yaw == pytest.approx(math.radians(225 + 135 - 360))
    assert pose_to_action(place_xyz, place_yaw, n, grid, pick_yaw=yaw) == (100, 150, 3)
    small = Grid(bounds=((0.0, 0.1), (0.0, 0.2), (0.0, 0.3)), pixel_size=0.01)
    assert pose_to_action(small.pix_to_xyz(13, 4, np.zeros(small.shape)), 0.0, n, small) == (13, 4, 0)


def test_transporter_baselines():
    cfg = BaselineConfig(pick_rotations=4, crop_size=5, unet_widths=(8, 8), n_rotations=8)
    torch.manual_seed(0)
    pick, place = TransporterLanPick(cfg), TransporterLanPlace(cfg)
    rgbd, text, rel, uv = inputs(2)
    with torch.no_grad():
        maps = pick(rgbd, text)
        assert maps.shape == (2, 4, H, W)
        # bin 0 is the plain UNet map; the relevancy map is ignored
        assert torch.allclose(maps[:, :1], F.interpolate(pick.unet(rgbd, text), scale_factor=2, mode="bilinear"))
        assert torch.equal(maps, pick(rgbd, text, rel))
        assert place(rgbd, text, rel, uv).shape == (2, 8, H, W)
        assert pick.kernel(text) is None


def test_cliport_baselines():
    cfg = BaselineConfig(crop_size=5, unet_widths=(8, 8), n_rotations=8)
    torch.manual_seed(0)
    pick, place = CLIPortPick(cfg), CLIPortPlace(cfg)
    rgbd, text, _, uv = inputs(2)
    clip_grid = torch.randn(2, 128, 4, 2)
    with torch.no_grad():
        assert pick(rgbd, text, clip_grid).shape == (2, 1, H, W)
        assert place(rgbd, text, clip_grid, uv).shape == (2, 8, H, W)
        other = pick(rgbd, text, torch.randn(2, 128, 4, 2))
        assert not torch.allclose(other, pick(rgbd, text, clip_grid))  # the semantic stream is used
    with pytest.raises(ValueError, match="clip_grid must be"):
        pick(rgbd, text, torch.randn(2, 64, 4, 2))


def test_baselines_share_the_gem_method_order():
    names = lambda cls: [m for m in vars(cls) if m in ("features", "kernel", "correlate", "logits", "forward")]
    for gem, base in [(PickModule, TransporterLanPick), (PickModule, CLIPortPick),
                      (PlaceModule, TransporterLanPlace), (PlaceModule, CLIPortPlace)]:
        assert names(base) == names(gem) == ["features", "kernel", "correlate", "logits", "forward"]
        paragraphs = [t.strip() for t in base.__doc__.strip().split("\n\n")]
        assert any(t.startswith("Differs from GEM in:") for t in paragraphs)
        assert paragraphs[-1].startswith("Differs from the original")  # what is still not as published


@pytest.mark.parametrize("cls", [TransporterLanPlace, CLIPortPlace])
def test_baseline_query_sees_only_the_window_at_the_pick(cls):
    """Crop before the query network: changing the scene outside the 41 px window (and outside the
    dense cells over it) leaves the kernel unchanged; changing it inside does not."""
    cfg = BaselineConfig(n_rotations=8)
    torch.manual_seed(0)
    place = cls(cfg)
    g = torch.Generator().manual_seed(1)
    rgbd, text = torch.rand(1, 4, 320, 160, generator=g), F.normalize(torch.randn(1, D, generator=g), dim=-1)
    clip_grid = torch.randn(1, 128, 80, 40, generator=g)
    uv = torch.tensor([[100, 60]])
    extra = (clip_grid,) if cls is CLIPortPlace else ()
    far, near = rgbd.clone(), rgbd.clone()
    far[..., 200:, :] = torch.rand_like(far[..., 200:, :])
    near[..., 95:105, 55:65] = torch.rand_like(near[..., 95:105, 55:65])
    with torch.no_grad():
        k0, k_far, k_near = (place.kernel(x, text, *extra, uv) for x in (rgbd, far, near))
    assert k0.shape == (1, 8, cfg.feature_channels, cfg.crop_size, cfg.crop_size)
    assert torch.equal(k0, k_far) and not torch.allclose(k0, k_near)


def test_cliport_streams_fuse_language_at_every_decoder_layer_and_take_laterals():
    from gem_lite.models.baselines import TwoStream
    cfg = BaselineConfig()
    net = TwoStream(cfg, 1)
    assert len(net.text_proj) == len(net.decoder) == len(cfg.unet_widths)
    calls = []
    for proj in net.text_proj:
        proj.register_forward_hook(lambda m, i, o: calls.append(o.shape))
    lateral_inputs = []
    for block in net.decoder:
        block.register_forward_hook(lambda m, i, o: lateral_inputs.append(i[0].shape[1]))
    rgbd, text, _, _ = inputs(1)
    with torch.no_grad():
        net(rgbd, text, torch.randn(1, 128, H // 4, W // 4))
    assert [c[1] for c in calls] == list(reversed(cfg.unet_widths))  # one text product per decoder layer
    w = list(reversed(cfg.unet_widths))
    assert lateral_inputs == [w[0] + w[0], w[0] + w[1], w[1] + w[2]]  # semantic + spatial lateral channels


def test_maps_to_simulator_action_and_back():
    # Hot cells: pick (u=40, v=90, bin 3 of 12 = 90 deg), place (u=250, v=20, bin 10 = delta 300 deg).
    grid = DEFAULT_GRID
    pick_map, place_map = torch.zeros(12, *grid.shape), torch.zeros(12, *grid.shape)
    pick_map[3, 40, 90] = place_map[10, 250, 20] = 1.0
    action = maps_to_action(pick_map, place_map, np.zeros(grid.shape), grid)
    assert action.pick.position[0] == pytest.approx(0.25 + 90.5 * 0.003125)  # x from the column
    assert action.pick.position[1] == pytest.approx(-0.5 + 40.5 * 0.003125)  # y from the row
    assert action.pick.yaw == pytest.approx(math.pi / 2)
    assert action.place.yaw == pytest.approx(math.radians(30))  # 90 + 300 - 360
    assert action.place.yaw - action.pick.yaw == pytest.approx(math.radians(300 - 360))  # the object's turn
    assert pose_to_action(action.pick.position, action.pick.yaw, 12, grid) == (40, 90, 3)
    assert pose_to_action(action.place.position, action.place.yaw, 12, grid, pick_yaw=action.pick.yaw) == (250, 20, 10)


# ---- training loss on the native (stride-s) map -------------------------------------------------
def near_zero(n: int, h: int, w: int, scale: float = 50.0) -> float:
    """Loss bound of a logit ``scale`` above the n h w - 1 others: log(1 + (n h w - 1) e^-scale)."""
    return 1e-6 + n * h * w * math.exp(-scale)


def one_hot_logits(B: int, n: int, h: int, w: int, cells, scale: float = 50.0) -> torch.Tensor:
    """(B, n, h, w) logits: ``scale`` at each sample's (bin, row, col) cell, 0 elsewhere."""
    logits = torch.zeros(B, n, h, w)
    for b, (i, u, v) in enumerate(cells):
        logits[b, i, u, v] = scale
    return logits


@pytest.mark.parametrize("B", [1, 4])
def test_action_map_loss_bins_full_resolution_labels_to_native_cells(B):
    # Full-res pixel (u, v) belongs to native cell (u // 2, v // 2): a logit peaked there gives
    # ~zero loss, one shifted by a single cell (or bin) gives ~scale.
    n, h, w, s = 8, H // 2, W // 2, 2
    g = torch.Generator().manual_seed(B)
    uv = torch.stack([torch.randint(0, H, (B,), generator=g), torch.randint(0, W, (B,), generator=g)], 1)
    bins = torch.randint(0, n, (B,), generator=g)
    cells = [(int(i), int(u) // s, int(v) // s) for i, (u, v) in zip(bins, uv)]
    hit = one_hot_logits(B, n, h, w, cells)
    assert float(action_map_loss(hit, uv, bins, s)) < near_zero(n, h, w)
    shifted = [(i, (u + 1) % h, v) for i, u, v in cells]
    assert float(action_map_loss(one_hot_logits(B, n, h, w, shifted), uv, bins, s)) == pytest.approx(50, abs=1e-3)
    other_bin = [((i + 1) % n, u, v) for i, u, v in cells]
    assert float(action_map_loss(one_hot_logits(B, n, h, w, other_bin), uv, bins, s)) == pytest.approx(50, abs=1e-3)
    # Both pixels of a native cell share its label; the next pixel starts the next cell.
    assert float(action_map_loss(hit, uv // s * s + 1, bins, s)) < near_zero(n, h, w)
    far = torch.where(uv // s * s + s < torch.tensor([H, W]), uv // s * s + s, uv // s * s - 1)
    assert float(action_map_loss(hit, far, bins, s)) == pytest.approx(50, abs=1e-3)


def test_action_map_loss_gradient_has_no_denormals():
    """Sharp maps: the softmax tails underflow; the gradient reaching the network must hold exact
    zeros there (denormals made the backward 30-40x slower on worker threads), and keep every
    entry that matters. The reference gradient, (softmax - one-hot) / B, is computed in float64."""
    logits = torch.zeros(2, 4, 8, 8)
    logits[:, :, :4] = -85.0  # exp(-85) = 1.2e-37: tail probabilities just above the denormal range
    logits[:, :, 4:] = -95.0  # exp(-95) = 5.5e-42: denormal in float32
    logits[0, 1, 2, 3] = logits[1, 2, 5, 5] = 0.0
    uv, bins = torch.tensor([[4, 6], [10, 10]]), torch.tensor([1, 2])  # cells (2, 3) and (5, 5) at stride 2
    target = torch.tensor([1 * 64 + 2 * 8 + 3, 2 * 64 + 5 * 8 + 5])
    flat = logits.double().reshape(2, -1)
    reference = ((flat.softmax(1) - torch.nn.functional.one_hot(target, flat.shape[1])) / 2).reshape(logits.shape)
    tiny = torch.finfo(torch.float32).tiny
    assert ((reference != 0) & (reference.abs() < tiny)).any()  # the scenario has denormal-range entries
    flushed = logits.clone().requires_grad_(True)
    action_map_loss(flushed, uv, bins, 2).backward()
    g = flushed.grad.double()
    assert not ((g != 0) & (g.abs() < tiny)).any()
    keep = reference.abs() >= 1e-30
    assert torch.allclose(g[keep], reference[keep], rtol=1e-5, atol=0) and (g[~keep] == 0).all()


def test_native_label_cell_matches_the_upsampled_argmax():
    # The label binning and the inference upsampling agree: the upsampled one-hot cell has its
    # argmax on a pixel the loss bins back to the same cell, including the border cells.
    n, h, w, s = 4, H // 2, W // 2, 2
    for u, v in [(0, 0), (5, 3), (h - 1, w - 1)]:
        logits = one_hot_logits(1, n, h, w, [(2, u, v)])
        fu, fv, fi = decode_action(to_action_grid(logits, s)[0])
        assert (fu // s, fv // s, fi) == (u, v, 2)
        assert float(action_map_loss(logits, torch.tensor([[fu, fv]]), torch.tensor([fi]), s)) < near_zero(n, h, w)


def test_action_map_loss_refuses_bad_labels():
    logits = torch.zeros(2, 8, H // 2, W // 2)
    with pytest.raises(ValueError, match="outside"):
        action_map_loss(logits, torch.tensor([[H, 0], [0, 0]]), torch.tensor([0, 0]), 2)  # row H is off the grid
    with pytest.raises(ValueError, match=r"\(B=2, 2\)"):
        action_map_loss(logits, torch.tensor([[0, 0]]), torch.tensor([0, 0]), 2)
    with pytest.raises(ValueError, match="native maps"):
        action_map_loss(logits[0], torch.tensor([[0, 0]]), torch.tensor([0]), 2)


@pytest.mark.parametrize("B", [1, 3])
def test_forward_is_the_upsampled_native_logits(B):
    pick, place = models()
    rgbd, text, rel, uv = inputs(B)
    base = BaselineConfig(crop_size=5, unet_widths=(8, 8), n_rotations=8)
    clip_grid = torch.randn(B, 128, 4, 2, generator=torch.Generator().manual_seed(0))
    torch.manual_seed(0)
    cases = [(pick, (rgbd, text, rel)), (place, (rgbd, text, rel, uv)), (TransporterLanPick(base), (rgbd, text)),
             (TransporterLanPlace(base), (rgbd, text, rel, uv)), (CLIPortPick(base), (rgbd, text, clip_grid)),
             (CLIPortPlace(base), (rgbd, text, clip_grid, uv))]
    with torch.no_grad():
        for model, args in cases:
            native = model.logits(*args)
            assert native.shape[-2:] == (H // 2, W // 2), type(model).__name__
            assert torch.equal(model(*args), to_action_grid(native, 2)), type(model).__name__


# ---- pick labels modulo the picked object's symmetry ----------------------------------------------
def test_symmetric_bins_mark_the_equivalent_yaws():
    from gem_lite.models import symmetric_bins
    yaw = torch.tensor([0.1, 0.1, 0.1, 0.0])
    sym = torch.tensor([math.pi / 2, 2 * math.pi, 0.0, 2 * math.pi / 5])
    mask = symmetric_bins(yaw, sym, 16)
    assert torch.nonzero(mask[0]).flatten().tolist() == [0, 4, 8, 12]
    assert torch.nonzero(mask[1]).flatten().tolist() == [0]
    assert mask[2].all()
    assert torch.nonzero(mask[3]).flatten().tolist() == [0, 3, 6, 10, 13]  # 72 deg: nearest bins of 22.5 deg


def test_masked_loss_is_minus_log_probability_of_the_set():
    from gem_lite.models import action_map_loss
    torch.manual_seed(0)
    logits = torch.randn(2, 8, 6, 5)
    mask = torch.zeros(2, 8, dtype=torch.bool)
    mask[0, [1, 5]] = True
    mask[1, 3] = True
    uv = torch.tensor([[4, 2], [10, 9]])  # full-resolution pixels, stride 2
    p = logits.reshape(2, -1).softmax(1).reshape(2, 8, 6, 5)
    expect = -(torch.log(p[0, [1, 5], 2, 1].sum()) + torch.log(p[1, 3, 5, 4])) / 2
    assert torch.allclose(action_map_loss(logits, uv, mask, 2), expect, atol=1e-6)
    one_hot = action_map_loss(logits, uv, torch.tensor([1, 3]), 2)
    assert action_map_loss(logits, uv, mask, 2) < one_hot  # the set holds more mass than its first bin


@pytest.mark.parametrize("task", ["put-block-in-bowl-seen-colors", "assembling-kits-seq-seen-colors",
                                  "pick-object-part-in-box-seen-colors"])
def test_symmetric_pick_labels_round_trip_to_the_oracle_action(env, task):
    """Every bin of the label set, decoded with the demonstrated place delta, is the oracle's action
    up to the object's symmetry: the same pick yaw modulo it (within half a bin), and the same turn
    of the object (place yaw - pick yaw), so the object lands where the oracle puts it."""
    from gem_lite.models import maps_to_action, pose_to_action, symmetric_bins
    from gem_lite.sim.oracle import oracle_action

    n = 16
    obs, info = env.reset(task, 10001, "test")
    action = oracle_action(env)
    symmetry = env.task.goals[0].pick_symmetry(0)
    delta = action.place.yaw - action.pick.yaw
    mask = symmetric_bins(torch.tensor([action.pick.yaw]), torch.tensor([symmetry]), n)[0]
    assert int(mask.sum()) == (n if symmetry == 0 else max(1, round(2 * math.pi / symmetry)))
    pu, pv, _ = pose_to_action(action.pick.position, action.pick.yaw, n)
    qu, qv, qi = pose_to_action(action.place.position, action.place.yaw, n, pick_yaw=action.pick.yaw)
    heightmap = obs.top_down.heightmap
    for b in torch.nonzero(mask).flatten().tolist():
        pick_map, place_map = torch.zeros(n, 320, 160), torch.zeros(n, 320, 160)
        pick_map[b, pu, pv], place_map[qi, qu, qv] = 1.0, 1.0
        decoded = maps_to_action(pick_map, place_map, heightmap)
        if symmetry > 0:
            off = (decoded.pick.yaw - action.pick.yaw) % symmetry
            assert min(off, symmetry - off) <= math.pi / n + 1e-6
        turn = (decoded.place.yaw - decoded.pick.yaw - delta) % (2 * math.pi)
        assert min(turn, 2 * math.pi - turn) <= math.pi / n + 1e-6
        assert np.allclose(decoded.pick.position[:2], action.pick.position[:2], atol=0.0032)
