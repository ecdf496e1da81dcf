"""The pose-aware network (wag.nn.pose) and its training samples (wag.nn.pose_data), checked
against independent computations: the tile's symmetry, separate passes, brute-force loops."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from wag.nn.losses import IGNORE, NEG, POS, SEMI
from wag.nn.model import ModelConfig, SiameseNet, to_input
from wag.nn.pose import (
    PoseModelConfig,
    PoseNet,
    bin_heading,
    embed_tiles_headings,
    heading_bin,
    heading_crop_index,
    init_backbones_from,
    polar_grid,
)
from wag.nn.pose_data import (
    camera_fov,
    pinhole_from_panoramas,
    pose_labels,
    pose_retrieval,
)

SMALL = dict(channels=(8, 8, 16, 16), heads=2, dim=16)


def _net(**kw) -> PoseNet:
    torch.manual_seed(0)
    net = PoseNet(PoseModelConfig(**{**SMALL, **kw})).eval()
    with torch.no_grad():  # non-trivial BatchNorm statistics
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 1.5)
        for safa in (net.ground_safa, net.aerial_safa):  # spatial weights far from uniform
            for p in (safa.w1, safa.w2):
                p.normal_(0.0, 0.3)
    return net


def _tiles(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, 64, 64, 3), dtype=np.uint8)


@pytest.mark.parametrize("crop", [4, None])
def test_rotating_the_tile_a_quarter_turn_shifts_the_bins_by_a_quarter(crop) -> None:
    net = _net(crop_cols=crop)
    x = _tiles(3)
    rot = np.ascontiguousarray(np.rot90(x, -1, axes=(1, 2)))  # clockwise: north -> east
    with torch.no_grad():
        e = net.embed_aerial_headings(to_input(x))
        er = net.embed_aerial_headings(to_input(rot))
    k = net.config.headings
    # what a camera facing theta saw before, it sees facing theta + 90 after: bin k -> k + K/4
    np.testing.assert_allclose(er.numpy(), torch.roll(e, k // 4, dims=1).numpy(), atol=2e-5)
    assert float((er - e).abs().max()) > 1e-3  # the bins do differ


@pytest.mark.parametrize(("headings", "crop"), [(16, 4), (8, 4), (8, None), (16, 3)])
def test_one_pass_equals_a_pass_per_heading_on_rolled_polar_maps(headings, crop) -> None:
    net = _net(headings=headings, crop_cols=crop)
    x = to_input(_tiles(2, 1))
    with torch.no_grad():
        one = net.embed_aerial_headings(x)
        polar = net.polar(x)
        step = net.config.polar_hw[1] // headings
        for k in range(headings):
            # heading theta_k brought to where heading 0 is, then bin 0's embedding
            rolled = torch.roll(polar, -k * step, dims=3)
            sep = net.embed_features(net.aerial_features(rolled))[:, 0]
            np.testing.assert_allclose(one[:, k].numpy(), sep.numpy(), atol=2e-5)


def test_crop_columns_are_centred_on_the_heading() -> None:
    # feature column m looks at azimuth 22.5 m - 11.25: bin 0 (north) keeps 15, 0, 1, 2
    # (azimuths -33.75, -11.25, 11.25, 33.75)
    idx = heading_crop_index(16, 16, 4).numpy()
    assert idx[0].tolist() == [15, 0, 1, 2]
    assert idx[5].tolist() == [4, 5, 6, 7]
    az = 22.5 * idx - 11.25
    centre = np.degrees(np.angle(np.exp(1j * np.radians(az)).mean(axis=1))) % 360
    np.testing.assert_allclose(centre, bin_heading(np.arange(16), 16), atol=1e-9)
    assert heading_crop_index(16, 8, None).shape == (8, 16)


def test_polar_grid_samples_the_stated_points() -> None:
    # a tile whose channels are linear in the pixel column and row: bilinear sampling of it
    # returns the continuous coordinate exactly (away from the border)
    s, hp, wp = 64, 32, 128
    col, row = np.meshgrid(np.arange(s) + 0.5, np.arange(s) + 0.5)
    img = torch.from_numpy(np.stack([col, row, col * 0]).astype(np.float32))[None] / s
    out = F.grid_sample(img, polar_grid(s, (hp, wp)), align_corners=False)[0].numpy() * s
    for i, j in [(4, 0), (4, 4), (10, 37), (31, 100), (20, 68)]:
        r = (s / 2) * (hp - i) / hp
        a = 2 * math.pi * (j - 4) / wp  # azimuth clockwise from north
        assert out[0, i, j] == pytest.approx(s / 2 + r * math.sin(a), abs=1e-3)  # east
        assert out[1, i, j] == pytest.approx(s / 2 - r * math.cos(a), abs=1e-3)  # rows go south


def test_shapes_embed_tiles_and_errors() -> None:
    net = _net()
    e = embed_tiles_headings(net, _tiles(5), batch=2)
    assert e.shape == (5, 16, 16) and e.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(e, axis=2), 1.0, atol=1e-5)
    g = net.embed_ground(torch.rand(3, 3, 32, 32))
    assert g.shape == (3, 16)
    eg, ea = net(torch.rand(2, 3, 32, 32), to_input(_tiles(4)))
    assert eg.shape == (2, 16) and ea.shape == (4 * 16, 16)
    np.testing.assert_allclose(ea[16:32].detach().numpy(), e[1], atol=1e-5)  # tile * K + k
    with pytest.raises(ValueError, match="headings"):
        PoseModelConfig(headings=5)
    with pytest.raises(ValueError, match="crop_cols"):
        PoseModelConfig(crop_cols=17)
    with pytest.raises(ValueError, match="aerial batch"):
        net.embed_aerial_headings(torch.rand(1, 3, 32, 32))
    with pytest.raises(ValueError, match="ground batch"):
        net.embed_ground(torch.rand(1, 3, 32, 128))


def test_heading_bins() -> None:
    assert heading_bin([0, 11.2, 11.3, 350, 359.9, 180], 16).tolist() == [0, 0, 1, 0, 0, 8]
    assert heading_bin(-22.5, 16) == 15
    assert bin_heading(4, 16) == 90.0


def test_pose_labels_match_a_loop() -> None:
    bins = torch.tensor([0, 5, 15])
    b, k = 3, 16
    for semi in (False, True):
        for nb in (False, True):
            lab = pose_labels(bins, k, semi, nb).numpy()
            assert lab.shape == (b, (2 if semi else 1) * b * k)
            for i in range(b):
                for col in range(lab.shape[1]):
                    half, rest = divmod(col, b * k)
                    tile, kk = divmod(rest, k)
                    d = (kk - int(bins[i])) % k
                    if tile != i:
                        want = NEG
                    elif half == 1:
                        want = SEMI if d == 0 else IGNORE
                    elif d == 0:
                        want = POS
                    else:
                        want = SEMI if nb and d in (1, k - 1) else NEG
                    assert lab[i, col] == want, (semi, nb, i, col)
    with pytest.raises(ValueError, match="bins"):
        pose_labels(torch.tensor([16]), 16, True, True)


def _bilinear_pixel(pano, az_deg, el_deg, e=45.0):
    hp, wp, _ = pano.shape
    c = az_deg * wp / 360.0
    r = min(max(hp * (1 - el_deg / e) / 2 - 0.5, 0.0), hp - 1.0)
    c0, r0 = math.floor(c), math.floor(r)
    fc, fr = c - c0, r - r0
    r1 = min(r0 + 1, hp - 1)
    p = pano.astype(np.float64)
    top = p[r0, c0 % wp] * (1 - fc) + p[r0, (c0 + 1) % wp] * fc
    bot = p[r1, c0 % wp] * (1 - fc) + p[r1, (c0 + 1) % wp] * fc
    return top * (1 - fr) + bot * fr


def test_pinhole_from_panoramas_matches_a_per_pixel_loop() -> None:
    rng = np.random.default_rng(3)
    panos = rng.integers(0, 256, (2, 32, 128, 3), dtype=np.uint8)
    heads, fovs = np.array([10.0, 300.5]), np.array([90.0, 64.0])
    out = pinhole_from_panoramas(panos, heads, fovs, (32, 32))
    assert out.shape == (2, 32, 32, 3) and out.dtype == np.uint8
    for b in range(2):
        f = 16 / math.tan(math.radians(fovs[b]) / 2)
        for r, c in [(0, 0), (15, 16), (31, 31), (7, 22), (20, 3)]:
            u, v = c + 0.5 - 16, 16 - r - 0.5
            az = heads[b] + math.degrees(math.atan2(u, f))
            el = math.degrees(math.atan2(v, math.hypot(f, u)))
            want = _bilinear_pixel(panos[b], az, el)
            np.testing.assert_allclose(out[b, r, c], want, atol=0.51)
    assert camera_fov("fov90") == (90.0, 90.0) and camera_fov("fov60-100") == (60.0, 100.0)
    with pytest.raises(ValueError, match="data.camera"):
        camera_fov("fisheye")


def test_pose_retrieval_numbers() -> None:
    q, n, k = 3, 4, 8
    sim = np.zeros((q, n, k), np.float32)
    theta = np.array([0.0, 90.0, 181.0])  # bins 0, 2, 4
    sim[0, 0, 0] = 1.0  # right tile, right bin
    sim[1, 1, 3] = 1.0  # right tile, next bin (45 degrees off)
    sim[2, 3, 4] = 1.0  # wrong tile at the right bin; its own best bin is 6 (89 degrees off)
    sim[2, 2, 6] = 0.5
    out = pose_retrieval(sim, np.array([0, 1, 2]), theta)
    assert out["r1_pose"] == pytest.approx(1 / 3)
    assert out["r1_tile"] == pytest.approx(2 / 3)
    assert out["heading_err_med_deg"] == pytest.approx(1.0)  # errors 0, 45, 1
    assert out["own_heading_err_med_deg"] == pytest.approx(45.0)  # errors 0, 45, 89
    assert out["own_bin_acc"] == pytest.approx(1 / 3)


def test_checkpoint_round_trip_and_panorama_configs_unchanged(tmp_path) -> None:
    from wag.nn.checkpoint import load_checkpoint, save_checkpoint

    net = _net()
    path = save_checkpoint(tmp_path / "p.pt", net, {"camera": "fov90"})
    loaded, meta = load_checkpoint(path, device="cpu")
    assert isinstance(loaded, PoseNet) and loaded.config == net.config
    assert meta["camera"] == "fov90" and meta["model_config"]["kind"] == "pose"
    x = to_input(_tiles(2))
    np.testing.assert_allclose(
        loaded.embed_aerial_headings(x).detach().numpy(),
        net.embed_aerial_headings(x).detach().numpy(),
        atol=1e-6,
    )
    # the panorama network's recorded config (the manifest lock holds it) keeps its keys
    assert set(ModelConfig().to_dict()) == {
        "backbone",
        "channels",
        "heads",
        "dim",
        "aerial_px",
        "pano_hw",
    }


def test_init_backbones_from_a_panorama_network() -> None:
    torch.manual_seed(1)
    pano = SiameseNet(ModelConfig(channels=SMALL["channels"], heads=2, dim=16))
    net = _net()
    init_backbones_from(net, pano)
    convs = lambda seq: [m for m in seq if isinstance(m, torch.nn.Conv2d)]  # noqa: E731
    for a, b in zip(convs(net.ground_backbone), convs(pano.ground.backbone), strict=True):
        assert torch.equal(a.weight, b.weight)
    for a, b in zip(convs(net.aerial_backbone), convs(pano.aerial.backbone), strict=True):
        assert torch.equal(a.weight, b.weight)
    with pytest.raises(ValueError, match="channels"):
        init_backbones_from(_net(channels=(8, 8, 16, 32)), pano)


def test_training_a_pose_network_runs_and_resumes(tmp_path) -> None:
    from wag.nn.batches import ArrayPairs
    from wag.nn.checkpoint import load_checkpoint
    from wag.nn.train import train, train_config

    rng = np.random.default_rng(0)

    def pairs(n: int, name: str) -> ArrayPairs:
        img = lambda *s: rng.integers(0, 256, (n, *s, 3), dtype=np.uint8)  # noqa: E731
        xy = rng.uniform(0, 5000, (n, 2))
        return ArrayPairs(img(32, 128), img(64, 64), img(64, 64), xy, np.zeros((n, 2)), 50.0, name)

    data = (pairs(64, "train"), pairs(32, "val"))
    conf = train_config(
        "pose",
        {
            "init": None,
            "model": {"channels": [8, 8, 16, 16], "heads": 2, "dim": 16},
            "optim": {"epochs": 2, "batch_size": 16},
            "data": {"n_train": 64, "n_val": 32},
        },
    )
    a = train(conf, tmp_path / "a", preset="pose", datasets=data, progress=False)
    train(conf, tmp_path / "b", preset="pose", datasets=data, progress=False, stop_after_epochs=1)
    b = train(conf, tmp_path / "b", preset="pose", datasets=data, progress=False)
    (ma, meta), (mb, _) = load_checkpoint(a, device="cpu"), load_checkpoint(b, device="cpu")
    assert isinstance(ma, PoseNet) and meta["camera"] == "fov90"
    for (name, pa), pb in zip(ma.state_dict().items(), mb.state_dict().values(), strict=True):
        assert torch.equal(pa, pb), name  # an interrupted and resumed run: the same weights
    row = meta["history"][-1]
    for key in ("val_r1_pose", "val_r1_tile", "val_heading_err_med_deg", "val_loss"):
        assert np.isfinite(row[key])


def test_pose_query_statistics_match_a_loop() -> None:
    from wag.nn.evaluate_pose import PoseQueries, pose_query_statistics

    net = _net()
    rng = np.random.default_rng(5)
    q, n, k = 5, 6, 16
    db = np.array([3, 7, 8, 20, 21, 40])
    tiles = rng.normal(size=(n, k, 16)).astype(np.float32)
    tiles /= np.linalg.norm(tiles, axis=2, keepdims=True)
    images = rng.integers(0, 256, (q, 32, 32, 3), dtype=np.uint8)
    queries = PoseQueries(
        np.zeros((q, 2)),
        np.ones(q, np.int8),
        db[[0, 2, 2, 5, 1]],
        rng.uniform(0, 360, q),
        images,
        "fov90",
    )
    st = pose_query_statistics(net, queries, db, tiles)
    with torch.no_grad():
        g = net.embed_ground(to_input(images)).numpy()
    for i in range(q):
        sim = np.array([[g[i] @ tiles[t, b] for b in range(k)] for t in range(n)])
        t_true = int(np.flatnonzero(db == queries.tile[i])[0])
        b_true = int(round(queries.heading_deg[i] * k / 360)) % k
        assert st["sim_true"][i] == pytest.approx(sim[t_true, b_true], abs=1e-5)
        assert st["z"][i] == pytest.approx(sim.max() - sim[t_true, b_true], abs=1e-5)
        bt, bb = np.unravel_index(np.argmax(sim), sim.shape)
        assert st["best_tile"][i] == db[bt] and st["best_bin"][i] == bb
        assert st["rank_pose"][i] == np.sum(sim >= sim[t_true, b_true]) - 1


def test_pose_training_configuration_checks() -> None:
    from wag.config import ConfigError
    from wag.nn.train import model_config_of, train_config

    conf = train_config("pose", {"data": {"camera": "fov60-100"}})
    assert conf["init"] == "multi-trinomial" and conf["model"]["kind"] == "pose"
    assert model_config_of(conf) == PoseModelConfig()
    with pytest.raises(ConfigError, match="model.kind pose"):
        train_config("baseline", {"data": {"camera": "fov90"}})
    with pytest.raises(ConfigError, match="data.camera"):
        train_config("pose", {"data": {"camera": "fisheye"}})
    with pytest.raises(ConfigError, match="camera"):
        train_config("pose", {"data": {"camera": None}})
    with pytest.raises(ConfigError, match="channels"):
        train_config("pose", {"model": {"channels": [16, 16, 32, 32]}})
    with pytest.raises(ConfigError, match="hard_frac"):
        train_config("pose", {"mining": {"hard_frac": 0.5}})


def test_evaluate_pose_retrieval_in_a_world(chicago) -> None:
    from wag.nn.evaluate_pose import embed_tiles_pose, evaluate_pose_retrieval
    from wag.world.camera import Camera

    net = _net()
    cam = Camera.from_name("fov90")
    db = np.asarray(chicago.tile_indices_of_split("test"))
    tiles = embed_tiles_pose(chicago, net, db[:40], batch=16, progress=False)
    want = embed_tiles_headings(
        net, np.stack([chicago.render_tile(*chicago.grid.ij_of_index(t)) for t in db[[0, 39]]])
    )
    np.testing.assert_allclose(tiles[[0, 39]], want, atol=1e-5)  # in the order asked for
    res, stats = evaluate_pose_retrieval(chicago, net, cam, "test", 3, 0, progress=False)
    assert set(res) == {"all", "positive", "semi_positive"}
    assert len(stats["z"]) == 6 and np.all(stats["z"] >= 0)
    assert np.all(np.isin(stats["best_tile"], db))
    assert 0.0 <= res["all"]["r1_pose"] <= res["all"]["r1_tile"] <= 1.0


@pytest.mark.parametrize(("k", "flip"), [(0, False), (1, False), (3, False), (0, True), (2, True)])
def test_augment_view_is_the_panoramas_rigid_motion(k, flip) -> None:
    # a camera view under a quarter turn / mirror of the world about the location is the view
    # of the turned panorama (wag.nn.batches.rotate_views) at the turned heading
    from wag.nn.batches import rotate_views
    from wag.nn.pose_views import augment_view

    rng = np.random.default_rng(k + 10 * flip)
    pano = rng.integers(0, 256, (1, 32, 128, 3), dtype=np.uint8)
    aerial = rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)
    theta = 37.0
    view = pinhole_from_panoramas(pano, [theta], [90.0])[0]
    img, th, (a,) = augment_view(view, theta, [aerial], k, flip)
    turned, (a_want,) = rotate_views(pano[0], [aerial], k, flip)
    want = pinhole_from_panoramas(turned[None], [th], [90.0])[0]
    np.testing.assert_allclose(img.astype(int), want.astype(int), atol=1)
    assert np.array_equal(a, a_want)
    assert th == pytest.approx(((-theta if flip else theta) + 90 * k) % 360)


def test_pose_collate_uses_the_views_at_their_headings() -> None:
    from wag.nn.batches import ArrayPairs
    from wag.nn.pose_data import pose_collate
    from wag.nn.pose_views import ViewPairs

    rng = np.random.default_rng(2)
    n = 6
    img = lambda *s: rng.integers(0, 256, (n, *s, 3), dtype=np.uint8)  # noqa: E731
    ds = ArrayPairs(img(32, 128), img(64, 64), img(64, 64), rng.uniform(0, 900, (n, 2)),
                    np.zeros((n, 2)), 50.0)  # fmt: skip
    views = {"image": img(32, 32), "heading_deg": rng.uniform(0, 360, n)}
    vp = ViewPairs(ds, views)
    assert len(vp) == n and vp.footprint_m == 50.0 and vp.locations_xy is ds.locations_xy
    pose = {"camera": "fov90", "headings": 16, "ground_hw": [32, 32], "view_share": 1.0}
    b = pose_collate([vp[i] for i in range(n)], True, pose, np.random.default_rng(0), False)
    np.testing.assert_allclose(b.ground.numpy(), to_input(views["image"]).numpy())
    assert b.bins.tolist() == heading_bin(views["heading_deg"], 16).tolist()
    b0 = pose_collate([vp[i] for i in range(n)], True, {**pose, "view_share": 0.0},
                      np.random.default_rng(0), False)  # fmt: skip
    want = pinhole_from_panoramas(ds.ground, b0.headings_deg, np.full(n, 90.0))
    np.testing.assert_allclose(b0.ground.numpy(), to_input(want).numpy())


def test_world_of_sample_undoes_the_world_offsets() -> None:
    from wag.nn.data import WORLD_OFFSET_M
    from wag.nn.pose_views import world_of_sample

    local = np.array([[10.0, 20.0], [9000.0, -300.0], [-50.0, 15000.0]])
    xy = local + np.array([0, 1, 3])[:, None] * WORLD_OFFSET_M
    assert world_of_sample(xy).tolist() == [0, 1, 3]
