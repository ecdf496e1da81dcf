"""The camera localiser (issue 28, ReWAG): ``Localizer(camera=...)`` with a pose network's
database of (tile, heading bin) rows steps as the experiments' pose run does (``track_route``,
bit for bit), a camera drive goes through ``wag localize`` with heading columns, and the bad
inputs of a camera localiser end in one line.

A small synthetic scenario (random unit (tile, bin) vectors on a 16 x 16 grid, queries that are
the true cell's vector plus noise) for the step; the synthetic Singapore (256 tiles) and a tiny
random pose network for the drive.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
import torch

from wag.errors import UserError
from wag.experiments import RunInputs, track_route
from wag.experiments.runner import initial_distribution
from wag.filter.measurement import GaussianModel
from wag.geo import LocalFrame, TileGrid
from wag.localizer import Localizer, Prior
from wag.nn.pose import PoseModelConfig
from wag.system.presets import make_config
from wag.system.seeding import filter_rng, scenario_rng
from wag.tiles.database import TileDatabase, database_meta
from wag.tiles.similarity import TileEmbeddings
from wag.world import body_odometry

GRID = TileGrid((0.0, 0.0), 60.0, 16, 16)
FRAME = LocalFrame(41.8, -87.7)
K, DIM, N_STEPS = 8, 16, 12
TINY = PoseModelConfig(channels=(8, 8, 16, 16), heads=2, dim=DIM, headings=K)


def route() -> tuple[np.ndarray, np.ndarray]:
    """``(xy (T, 2), heading (T,))``: 60 m steps with two right turns, inside :data:`GRID`."""
    turns = np.zeros(N_STEPS)
    turns[[4, 8]] = 90.0
    heading = np.mod(30.0 + np.cumsum(turns), 360.0)
    th = np.radians(heading)
    steps = np.c_[np.sin(th), np.cos(th)] * 60.0
    return np.cumsum(np.r_[[[300.0, 300.0]], steps[:-1]], axis=0), heading


def scenario(seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """``(rows (n_tiles * K, D), queries (T, D))``: the query of step ``t`` near the row of its
    true (tile, heading bin)."""
    rng = np.random.default_rng(seed)
    e = rng.standard_normal((GRID.n_tiles * K, DIM)).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    xy, heading = route()
    cell = GRID.index_of_xy(xy) * K + np.floor(heading * K / 360.0 + 0.5).astype(int) % K
    q = e[cell] + 0.3 * rng.standard_normal((N_STEPS, DIM)).astype(np.float32)
    return e, (q / np.linalg.norm(q, axis=1, keepdims=True)).astype(np.float32)


def pose_database(rows: np.ndarray) -> TileDatabase:
    """The database file's form of ``rows``: ``(n_tiles, K * D)``, a pose network's meta."""
    e = np.ascontiguousarray(rows.reshape(GRID.n_tiles, K * DIM))
    config = {**TINY.to_dict(), "pano_hw": list(TINY.ground_hw)}
    meta = database_meta(GRID, FRAME, {"name": "t"}, {"name": "p", "sha256": "0" * 64}, config, e)
    return TileDatabase(e, GRID, FRAME, meta)


def _conf(checkpoint, system: str = "rewag") -> dict:
    over = {"n_particles": 3000, "init": {"sigma_m": 150.0, "offset_m": 60.0}}
    return make_config(
        "chicago-c1-fov90", system, {**over, "system": {"checkpoint": str(checkpoint)}}
    )


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny random pose network's checkpoint and a panorama network's."""
    from wag.nn import ModelConfig, SiameseNet, save_checkpoint
    from wag.nn.pose import PoseNet

    root = tmp_path_factory.mktemp("camera")
    torch.manual_seed(0)
    pose = save_checkpoint(root / "pose.pt", PoseNet(TINY), {"preset": "t", "camera": "fov90"})
    pano = save_checkpoint(root / "pano.pt", SiameseNet(ModelConfig(dim=DIM)), {"preset": "t"})
    return root, pose, pano


@pytest.mark.parametrize("system", ["rewag", "rewag-compass"])
def test_a_camera_localizer_steps_as_the_experiments_pose_run(system, tiny):
    """Same inputs, same seeds: ``Localizer(camera="fov90").step(embedding=..., odometry=(fwd,
    left, dyaw))`` gives ``track_route``'s position, heading and spread bit for bit, and its
    heading is the circular mean of the cloud (recomputed here)."""
    rows, q = scenario()
    xy, heading = route()
    conf = _conf(tiny[1], system)
    odo = body_odometry(xy, heading, 0.02, 1.0, scenario_rng("chicago-c1-fov90", 0, "odometry"))
    init = initial_distribution(conf, xy[0], 0)
    if system == "rewag-compass":
        init["heading"] = {"kind": "compass", "mean_deg": 37.5, "sigma_deg": 10.0}
    tiles = TileEmbeddings(rows, dtype=conf["embedding"]["storage_dtype"])  # as the runs store it
    inputs = RunInputs(GRID, xy, tiles, q, GaussianModel(0.1))
    inputs.truth_heading_deg = heading
    table = track_route(inputs, odo, init, conf, filter_rng("chicago-c1-fov90", system, 0))
    prior = Prior.from_init(init)
    assert (prior.heading_deg is not None) == (system == "rewag-compass")
    rng = filter_rng("chicago-c1-fov90", system, 0)
    loc = Localizer(pose_database(rows), None, conf, GaussianModel(0.1), rng, prior, camera="fov90")
    assert loc.pose and loc.n_bins == K and loc.tiles.n_tiles == GRID.n_tiles * K
    for t in range(N_STEPS):
        est = loc.step(
            embedding=q[t],
            odometry=None if t == 0 else odo[t - 1],
            truth_xy=xy[t],
            truth_heading_deg=heading[t],
        )
        assert est.xy[0] == table["estimate_x"][t] and est.xy[1] == table["estimate_y"][t]
        assert est.heading_deg == table["estimate_heading_deg"][t]
        assert est.heading_spread_deg == table["heading_spread_deg"][t]
        assert est.ess == table["ess"][t] and est.true_rank == table["true_rank"][t]
        assert est.record.metrics["heading_error_deg"] == table["heading_error_deg"][t]
        h = est.record.headings_deg.astype(np.float64)
        w = np.exp(est.record.log_weights.astype(np.float64))
        w /= w.sum()
        z = np.sum(w * np.exp(1j * np.radians(h)))
        mean = np.degrees(np.arctan2(z.imag, z.real)) % 360.0  # clockwise from north
        assert abs((est.heading_deg - mean + 180.0) % 360.0 - 180.0) < 1e-3
        assert est.heading_spread_deg == pytest.approx(
            np.degrees(np.sqrt(-2 * np.log(abs(z)))),
            abs=0.01,  # float32 sums
        )
    assert table["heading_error_deg"].iloc[-1] < 360.0 / K  # it found the heading
    loc.close()


def test_prior_compass_round_trips_and_bad_headings_are_refused():
    p = Prior.gaussian((10.0, 20.0), 30.0).with_compass(-90.0, 5.0)
    assert p.heading_deg == 270.0 and Prior.parse(p.spec()) == p
    assert p.init()["heading"] == {"kind": "compass", "mean_deg": 270.0, "sigma_deg": 5.0}
    assert Prior.parse("uniform+compass:45,0") == Prior.uniform().with_compass(45.0)
    assert Prior.from_init(p.init()) == p and "heading" not in Prior.uniform().init()
    for bad in ("uniform+compass:1", "exact:1,2+north:1,2", "uniform+compass:1,-3"):
        with pytest.raises(UserError, match=re.escape(f"--prior '{bad}'")):
            Prior.parse(bad)
    with pytest.raises(ValueError, match="heading_deg must be a finite"):
        Prior.uniform().with_compass(float("nan"))


def test_bad_camera_inputs_end_in_one_line(tiny):
    root, pose, pano = tiny
    rows, q = scenario()
    conf = _conf(pose)
    db = pose_database(rows)
    loc = Localizer(db, None, conf, GaussianModel(0.1), np.random.default_rng(0), camera="fov90")
    loc.step(embedding=q[0])
    with pytest.raises(ValueError, match=r"two numbers \(east, north\).*forward_m, left_m"):
        loc.step(embedding=q[1], odometry_xy=(3.0, 4.0))
    with pytest.raises(ValueError, match="three finite numbers"):
        loc.step(embedding=q[1], odometry=(3.0, np.nan, 1.0))
    with pytest.raises(ValueError, match="more than max_step_m"):
        loc.step(embedding=q[1], odometry=(3000.0, 0.0, 1.0))
    with pytest.raises(ValueError, match=r"camera image of \(64, 64\) pixels.*\(32, 32\)"):
        loc.prepare(np.zeros((64, 64, 3), np.uint8))
    with pytest.raises(ValueError, match="a camera localiser estimates its heading"):
        loc.prepare(np.zeros((32, 32, 3), np.uint8), heading_deg=10.0)
    with pytest.raises(UserError, match="give camera='fov90'"):
        Localizer(db, None, conf, GaussianModel(0.1), np.random.default_rng(0))
    with pytest.raises(UserError, match="use system rewag"):
        Localizer(db, None, _conf(pano, "wag"), None, None, camera="fov90")
    with pytest.raises(UserError, match="starts from a compass reading"):
        Localizer(db, None, _conf(pose, "rewag-compass"), GaussianModel(0.1), None, camera="fov90")
    with pytest.raises(UserError, match="use a pose network.*rewag-fov90.*fov-agnostic"):
        Localizer.from_checkpoint(pano, "singapore", camera="fov90")
    with pytest.raises(UserError, match="a compass heading is for a camera localiser"):
        Localizer.from_checkpoint(pano, "singapore", prior=Prior.uniform().with_compass(1.0))


def _camera_drive(folder, world, n: int = 5) -> None:
    """A camera drive of ``n`` fov90 views along Singapore's route (drive.py's writer)."""
    from wag.localizer.drive import write_drive
    from wag.world import Camera

    r = world.route("singapore")
    xy, heading = r.xy[:n], np.mod(r.heading_deg[:n], 360.0)
    camera = Camera.from_name("fov90")
    views = [world.render_view(p, h, camera, 0) for p, h in zip(xy, heading, strict=True)]
    odo = body_odometry(xy, heading, 0.02, 1.0, np.random.default_rng(3))
    meta = {"prior": {"kind": "gaussian", "mean_xy": list(xy[0]), "sigma_m": 60.0}}
    write_drive(
        folder,
        views,
        None,
        truth_xy=xy,
        meta=meta,
        odometry_body=odo,
        true_heading_deg=heading,
        camera=camera,
    )


def test_a_camera_drive_through_wag_localize_has_heading_columns(tiny, monkeypatch, capsys):
    from wag.cli import main
    from wag.localizer.run import HEADING_COLUMNS, drive_paths
    from wag.tiles.database import save_tile_database
    from wag.world import world_for

    root, pose, pano = tiny
    monkeypatch.setenv("WAG_DATA", str(root / "data"))
    world = world_for("singapore")
    db = Localizer.from_checkpoint(pose, world).database  # `wag embed --out`'s numbers
    save_tile_database(root / "tiles.npz", db.embeddings, db.meta)
    _camera_drive(root / "drive", world)
    argv = ["localize", str(root / "drive"), "--tiles", str(root / "tiles.npz"), "--quiet"]
    argv += ["--checkpoint", str(pose), "--out", str(root / "out"), "--set", "n_particles=500"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "5 fov90 views" in out and "system rewag" in out and "heading" in out
    paths = drive_paths(root / "out", "rewag", 0)
    steps = pd.read_parquet(paths["table"])
    assert set(HEADING_COLUMNS) <= set(steps.columns)
    for c in ("estimate_heading_deg", "heading_spread_deg", "heading_error_deg"):
        assert np.all(np.isfinite(steps[c])), c
    assert np.all((steps["estimate_heading_deg"] >= 0) & (steps["estimate_heading_deg"] < 360))
    d = np.abs((steps["estimate_heading_deg"] - steps["truth_heading_deg"] + 180.0) % 360 - 180)
    np.testing.assert_allclose(steps["heading_error_deg"], d, atol=1e-3)
    s = json.loads(paths["summary"].read_text())
    assert s["camera"] == "fov90" and s["config"]["experiment"] == "chicago-c1-fov90"
    assert np.isfinite(s["metrics"]["final_heading_deg"])
    assert np.isfinite(s["metrics"]["final_heading_error_deg"])
    assert paths["rrd"].stat().st_size > 0
    # the panorama network's database refuses the camera drive, in one line
    from wag.tiles import build_tile_database

    build_tile_database(world, str(pano), root / "pano.npz", progress=False, with_map=False)
    bad = ["localize", str(root / "drive"), "--tiles", str(root / "pano.npz"), "--quiet"]
    assert main([*bad, "--out", str(root / "out2")]) != 0
    err = capsys.readouterr().err.strip()
    assert "body-frame odometry" in err and "pose network" in err and "\n" not in err
