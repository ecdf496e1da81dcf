"""The online localiser: priors, panorama preparation, estimates, the tile database file, and the
step it shares with the experiments (a Localizer stepped by hand equals ``track_route()``).

Everything runs on a small synthetic scenario: random unit tile embeddings on a 16 x 16 grid,
queries that are the true tile's vector plus noise, a few hundred particles.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import torch

from wag.errors import UserError
from wag.experiments import RunInputs, track_route
from wag.experiments.runner import initial_distribution
from wag.filter.measurement import GaussianModel
from wag.geo import LocalFrame, TileGrid
from wag.localizer import Localizer, Prior, load_tile_database, save_tile_database
from wag.localizer.estimate import make_estimate
from wag.localizer.panorama import north_up, prepare_panorama
from wag.system.presets import make_config
from wag.system.seeding import filter_rng, scenario_rng
from wag.tiles.database import TileDatabase, TileDatabaseError, database_meta
from wag.tiles.similarity import TileEmbeddings
from wag.world import odometry

GRID = TileGrid((0.0, 0.0), 60.0, 16, 16)
FRAME = LocalFrame(41.8, -87.7)
DIM, N_STEPS = 16, 10


def scenario(seed: int = 3):
    """``(tiles (256, D), queries (T, D), truth (T, 2))``: a drive of 60 m steps in the grid."""
    rng = np.random.default_rng(seed)
    e = rng.standard_normal((GRID.n_tiles, DIM)).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    heading = np.cumsum(np.r_[0.0, np.full(N_STEPS - 1, 0.3)])
    truth = np.cumsum(np.c_[np.cos(heading), np.sin(heading)] * 60.0, axis=0) + [300.0, 300.0]
    q = e[GRID.index_of_xy(truth)] + 0.3 * rng.standard_normal((N_STEPS, DIM)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return e, q.astype(np.float32), truth


def database(e: np.ndarray, sha: str = "0" * 64) -> TileDatabase:
    meta = database_meta(
        GRID, FRAME, {"name": "test"}, {"name": "x", "sha256": sha}, _model_config(), e
    )
    return TileDatabase(e, GRID, FRAME, meta)


def _model_config() -> dict:
    from wag.nn import ModelConfig

    return ModelConfig(dim=DIM).to_dict()


# -- priors -----------------------------------------------------------------------------------


def test_prior_specs_round_trip_and_bad_ones_name_the_input():
    for p in (
        Prior.uniform(),
        Prior.gaussian((1.5, -2.25), 300.0),
        Prior.exact((10.0, 20.0)),
        Prior.gaussian_latlon((41.81, -87.72), 50.0),
        Prior.exact_latlon((1.29, 103.78)),
    ):
        assert Prior.parse(p.spec()) == p
    assert Prior.parse("gaussian:100,200,30").init() == {
        "kind": "gaussian",
        "mean_xy": pytest.approx(np.array([100.0, 200.0])),
        "sigma_m": 30.0,
    }
    for bad in ("gauss:1,2,3", "gaussian:1,2", "exact:a,b", "uniform:1", "gaussian:1,2,-5"):
        with pytest.raises(UserError, match=f"--prior '{bad}'"):
            Prior.parse(bad)
    # a lat/lon center goes through the database's frame
    xy = np.array([[250.0, -120.0]])
    latlon = FRAME.latlon_of_xy(xy)[0]
    got = Prior.gaussian_latlon(latlon, 10.0).init(FRAME)["mean_xy"]
    np.testing.assert_allclose(got, xy[0], atol=1e-6)


# -- panoramas --------------------------------------------------------------------------------


@pytest.mark.parametrize("heading", [0.0, 90.0, 211.5, -45.0, 359.0])
def test_heading_rolls_column_zero_to_north(heading):
    """Each column holds its own azimuth (degrees clockwise from north, column 0 at heading):
    after the roll, column k must hold 360 k / W, to within one column."""
    w = 720
    az = (heading + 360.0 * np.arange(w) / w) % 360.0
    image = np.zeros((2, w, 3), np.uint8)
    image[..., 0] = (az / 360.0 * 255).astype(np.uint8)[None]
    image[..., 1] = np.arange(w)[None] % 256
    image[..., 2] = np.arange(w)[None] // 256
    out = north_up(image, heading)
    col = out[0, :, 1].astype(int) + 256 * out[0, :, 2].astype(int)  # the source column
    got_az = (heading + 360.0 * col / w) % 360.0
    want = 360.0 * np.arange(w) / w
    diff = np.abs((got_az - want + 180.0) % 360.0 - 180.0)
    assert diff.max() <= 360.0 / w / 2 + 1e-9


def test_prepare_resizes_and_refuses_bad_images():
    img = np.random.default_rng(0).integers(0, 256, (32, 128, 3), dtype=np.uint8)
    assert prepare_panorama(img, (32, 128)) is img  # the network's size: untouched
    big = np.repeat(np.repeat(img, 4, axis=0), 4, axis=1)  # each pixel a 4 x 4 block
    small = prepare_panorama(big, (32, 128))
    assert small.shape == (32, 128, 3) and small.dtype == np.uint8 and small.flags.writeable
    np.testing.assert_array_equal(small, img)  # the mean of each 4 x 4 block
    # 3 x 3 blocks of a (6, 12) image shrunk to (2, 4): the block means (PIL rounds in fixed
    # point: within one level)
    tiny = np.random.default_rng(1).integers(0, 256, (6, 12, 3), dtype=np.uint8)
    means = tiny.reshape(2, 3, 4, 3, 3).astype(float).mean(axis=(1, 3))
    assert np.abs(prepare_panorama(tiny, (2, 4)).astype(float) - means).max() <= 1.0
    for bad, match in (
        (img.astype(np.float32), "uint8"),
        (img[..., :2], "3"),
        (img[..., 0], "RGB"),
        ([[0]], "numpy array"),
    ):
        with pytest.raises(ValueError, match=match):
            prepare_panorama(bad, (32, 128))


# -- estimates --------------------------------------------------------------------------------


def test_estimate_covariance_and_mass_against_a_loop():
    from wag.filter.record import StepRecord

    rng = np.random.default_rng(5)
    p = (rng.standard_normal((400, 2)) * [30.0, 80.0] + [500.0, 600.0]).astype(np.float32)
    w = rng.gamma(1.0, size=400)
    w /= w.sum()
    mean = (w[:, None] * p.astype(np.float64)).sum(axis=0)
    rec = StepRecord(3, p, np.log(w), mean, 1.0 / np.sum(w**2), weights=w)
    est = make_estimate(rec, 60.0, FRAME)
    cov = np.zeros((2, 2))
    mass = {}
    for k in range(len(p)):
        d = p[k].astype(np.float64) - mean
        cov += w[k] * np.outer(d, d)
        for r in (10.0, 60.0, 150.0):
            mass[r] = mass.get(r, 0.0) + w[k] * (np.hypot(*d) <= r)
    np.testing.assert_allclose(est.cov, cov, rtol=1e-9)
    assert est.spread_m == pytest.approx(np.sqrt(np.trace(cov)))
    for r, m in mass.items():
        assert est.mass_within(r) == pytest.approx(m, rel=1e-12)
    assert est.converged == (mass[60.0] >= 0.9)
    np.testing.assert_allclose(est.latlon, FRAME.latlon_of_xy(mean[None])[0])
    # a tight cloud is converged; the same shape ten times wider is not
    tight = (p - mean) / 20 + mean
    rec2 = StepRecord(4, tight.astype(np.float32), np.log(w), mean, 1.0, weights=w)
    assert make_estimate(rec2, 60.0, None).converged and not est.converged


# -- the tile database file -------------------------------------------------------------------


def test_database_round_trip_and_refusals(tmp_path):
    e, _, _ = scenario()
    db = database(e)
    path = save_tile_database(tmp_path / "t.npz", e, db.meta, map_png=b"\x89PNG fake")
    back = load_tile_database(path)
    np.testing.assert_array_equal(back.embeddings, e)
    assert back.grid == GRID and back.frame == FRAME and back.map_png == b"\x89PNG fake"
    with np.load(path, allow_pickle=False) as z:  # readable without pickle, documented keys
        assert set(z.files) == {"embeddings", "meta", "map_png"}
        meta = json.loads(str(z["meta"][()]))
    assert meta["format"] == "wag-tile-database" and meta["format_version"] == 1
    assert meta["embeddings_sha256"] == hashlib.sha256(e.tobytes()).hexdigest()
    # a corrupted array, a newer version, a truncated file, a missing file
    bad = e.copy()
    bad[0, 0] += 1e-3
    np.savez(tmp_path / "corrupt.npz", embeddings=bad, meta=np.array(json.dumps(meta)))
    with pytest.raises(TileDatabaseError, match="corrupted"):
        load_tile_database(tmp_path / "corrupt.npz")
    newer = {**meta, "format_version": 99}
    np.savez(tmp_path / "newer.npz", embeddings=e, meta=np.array(json.dumps(newer)))
    with pytest.raises(TileDatabaseError, match="format version 99"):
        load_tile_database(tmp_path / "newer.npz")
    (tmp_path / "cut.npz").write_bytes(path.read_bytes()[:5000])
    with pytest.raises(TileDatabaseError, match="cannot be read"):
        load_tile_database(tmp_path / "cut.npz")
    with pytest.raises(TileDatabaseError, match="no such file"):
        load_tile_database(tmp_path / "nosuch.npz")


def test_a_database_of_another_checkpoint_is_refused(tmp_path, monkeypatch):
    from wag.nn import ModelConfig, SiameseNet, save_checkpoint

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    torch.manual_seed(0)
    ck = save_checkpoint(tmp_path / "a.pt", SiameseNet(ModelConfig(dim=DIM)), {"preset": "t"})
    sha = hashlib.sha256(ck.read_bytes()).hexdigest()
    e, _, _ = scenario()
    save_tile_database(tmp_path / "ok.npz", e, database(e, sha).meta)
    save_tile_database(tmp_path / "other.npz", e, database(e, "f" * 64).meta)
    loc = Localizer.from_files(tmp_path / "ok.npz", ck, overrides={"n_particles": 100})
    est = loc.step(np.zeros((64, 256, 3), np.uint8))  # any size: resized to 32 x 128
    assert est.step == 0 and est.record.extra["panorama"].shape == (32, 128, 3)
    with pytest.raises(TileDatabaseError, match="embedded by checkpoint 'x'.*not by"):
        Localizer.from_files(tmp_path / "other.npz", ck)


# -- one step for the experiments and the localiser -------------------------------------------


@pytest.mark.parametrize("system", ["wag", "wag-grid"])
def test_a_localizer_stepped_by_hand_reproduces_the_experiment_loop(system):
    """The same seeds, the same inputs: ``Localizer.step(embedding=...)`` gives the estimates of
    ``track_route()`` bit for bit (one step code path), and its estimates read the same cloud as
    the table's metrics."""
    e, q, truth = scenario()
    conf = make_config("chicago-c1", system, {"n_particles": 500, "init": {"sigma_m": 200.0}})
    model = GaussianModel(0.1)
    odo = odometry(truth, 0.02, scenario_rng("chicago-c1", 0, "odometry"))
    init = initial_distribution(conf, truth[0], 0)
    inputs = RunInputs(GRID, truth, TileEmbeddings(e), q, model)
    table = track_route(inputs, odo, init, conf, filter_rng("chicago-c1", system, 0))
    loc = Localizer(
        database(e), None, conf, model, filter_rng("chicago-c1", system, 0), Prior.from_init(init)
    )
    for t in range(N_STEPS):
        est = loc.step(
            embedding=q[t], odometry_xy=(999.0, 999.0) if t == 0 else odo[t - 1], truth_xy=truth[t]
        )  # the first step's odometry is ignored
        assert est.xy[0] == table["estimate_x"][t] and est.xy[1] == table["estimate_y"][t]
        assert est.ess == table["ess"][t]
        assert est.record.metrics["error_m"] == table["error_m"][t]
        assert est.true_rank == table["true_rank"][t]
        assert est.mass_within(60.0, truth[t]) == pytest.approx(table["mass_within_m"][t], 1e-9)
        assert est.spread_m == pytest.approx(table["spread_m"][t], rel=1e-5)
    loc.close()
    with pytest.raises(RuntimeError, match="closed"):
        loc.step(embedding=q[0])


# -- a localiser without a database file ------------------------------------------------------


def test_from_checkpoint_steps_as_from_files_on_the_database_wag_embed_writes(
    tmp_path, monkeypatch
):
    """``Localizer.from_checkpoint(ckpt, world)`` embeds the world's tiles in memory: the same
    database as ``wag embed --out`` (:func:`wag.tiles.build_tile_database`), so the same
    estimates, bit for bit, on a tiny drive of real panoramas; ready embeddings are checked."""
    from wag.nn import ModelConfig, SiameseNet, save_checkpoint
    from wag.tiles import build_tile_database
    from wag.world import world_for

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    torch.manual_seed(0)
    ck = save_checkpoint(tmp_path / "r.pt", SiameseNet(ModelConfig(dim=DIM)), {"preset": "t"})
    world = world_for("singapore")  # 256 tiles
    build_tile_database(world, str(ck), tmp_path / "tiles.npz", progress=False, with_map=False)
    xy = world.route("singapore").xy[:4]
    odo = odometry(xy, 0.05, np.random.default_rng(0))
    panos = [world.render_panorama(p, size=(32, 128)) for p in xy]
    kw = {"preset": "singapore", "overrides": {"n_particles": 300}, "seed": 2}
    by_file = Localizer.from_files(tmp_path / "tiles.npz", ck, **kw)
    in_memory = Localizer.from_checkpoint(ck, world, **kw)
    assert in_memory.database.meta == by_file.database.meta
    for t, pano in enumerate(panos):
        step = {"panorama": pano, "odometry_xy": None if t == 0 else odo[t - 1]}
        a, b = by_file.step(**step), in_memory.step(**step)
        assert np.array_equal(a.xy, b.xy) and a.ess == b.ess and a.spread_m == b.spread_m
    e8 = by_file.database.embeddings[:, :8]  # of another dimension, as a synthetic study's
    e8 = e8 / np.linalg.norm(e8, axis=1, keepdims=True)
    bare = Localizer.from_checkpoint(ck, "singapore", embeddings=e8, network=False, **kw)
    assert bare.model is None and bare.step(embedding=e8[0]).step == 0
    with pytest.raises(UserError, match=r"shape \(256, 8\).*network=False"):
        Localizer.from_checkpoint(ck, "singapore", embeddings=e8, **kw)
