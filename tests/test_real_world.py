"""A fetched area opened as a world: tiles, mosaic windows and the map agree with the ground truth.

The "API" here is an in-process fake (``fakes.FakeApi``, fetched by the ``area`` fixture of
``conftest.py``) that renders each Static Maps image from a known orthophoto ``truth(x, y)``
through closed-form Web Mercator, so a crop or mosaic error shows up as a colour error.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fakes import truth

from wag.data.fetch_pano import fetch_route
from wag.world import Route
from wag.world.real import PairsNotAvailable, RealWorld, RealWorldError, resolve_area


def pixel_centres(center_xy, footprint_m, size):
    """``(S, S, 2)`` metres of the pixel centres of a north-up window."""
    u = (np.arange(size) + 0.5) / size * footprint_m - footprint_m / 2
    xx, yy = np.meshgrid(center_xy[0] + u, center_xy[1] - u)
    return np.stack([xx, yy], axis=-1)


def test_grid_and_frame_from_the_fetch(area):
    path, plan, _ = area
    w = RealWorld.open(path)
    assert (w.grid.rows, w.grid.cols, w.grid.tile_m) == (3, 4, 90.0)
    # world tile (0, 0) is area tile (2, 3): same centre in the same frame
    np.testing.assert_allclose(
        w.grid.center_xy(np.array([0, 0])), plan.grid.center_xy(np.array([2, 3]))
    )
    assert w.frame == plan.frame and w.name == "real:singapore"
    assert (
        plan.zoom == 17
    )  # 0.5 m/px target at 1.3 N gives 18, but 128 px x 0.597 m = 76 m < 90 m: one zoom out
    np.testing.assert_array_equal(w.tile_indices_of_split("test"), np.arange(12))
    assert w.split_regions == {"test": [w.grid.bounds]}


def test_tiles_are_their_exact_footprint(area):
    path, _, _ = area
    w = RealWorld.open(path)
    errs = []
    for flat, imgs in w.iter_tiles(size_px=24, batch=5):
        for f, img in zip(flat, imgs):
            expected = truth(pixel_centres(w.grid.center_xy_of_index(f), w.grid.tile_m, 24))
            errs.append(np.abs(img.astype(float) - expected))
    errs = np.stack(errs)
    assert errs.mean() < 0.8 and errs.max() < 3.0
    # a shift of one served pixel (~1.2 m) would be visible: check the test can fail
    shifted = truth(pixel_centres(w.grid.center_xy_of_index(0) + [3.0, 0.0], w.grid.tile_m, 24))
    assert np.abs(w.render_tile(0, 0, 24).astype(float) - shifted).mean() > 3 * errs.mean()


def test_aerial_window_across_tiles_is_seamless(area):
    path, _, _ = area
    w = RealWorld.open(path)
    corner = w.grid.center_xy(np.array([0, 0])) + [45.0, -45.0]  # the corner shared by four tiles
    for centre, fp, size in [(corner, 100.0, 40), (corner + [17.0, 9.0], 60.0, 33)]:
        img = w.render_aerial(centre, fp, size)
        err = np.abs(img.astype(float) - truth(pixel_centres(centre, fp, size)))
        assert err.mean() < 0.8 and err.max() < 4.0
    edge = w.render_aerial(
        w.grid.center_xy(np.array([0, 0])) + [-45.0, 0.0], 90.0, 30
    )  # half off the grid
    assert (edge[:, :15] == 0).all() and (edge[:, 15:] > 0).any()
    with pytest.raises(RealWorldError, match="one capture"):
        w.render_aerial(corner, 50.0, 8, capture="aerial2")


def test_fine_crops_at_any_centre_come_from_the_mosaic(area):
    """The coarse-to-fine stage's crop lattice on a real area: one window cut from the mosaic of
    the fetched tiles, each crop the ground truth of its node's footprint, across tile seams."""
    from types import SimpleNamespace

    from wag.filter.fine import FineMeasurement
    from wag.system.fine import CropLattice

    path, _, _ = area
    w = RealWorld.open(path)
    model = SimpleNamespace(config=SimpleNamespace(aerial_px=24))  # only the input size is read
    lattice = CropLattice(w, model, 45.0, 22.5)  # 3.75 m pixels: 6 px steps, 5 x 5 crops
    assert (lattice.side, lattice.step_px, lattice.size_px) == (5, 6, 48)
    centre = w.grid.center_xy(np.array([1, 1])) + [45.0 + 7.0, -45.0 + 3.0]  # near a corner
    c, window = lattice.window(centre)
    crops = lattice.crops(window)
    nodes = FineMeasurement(c + [-45.0, 45.0], lattice.step_m, np.zeros((5, 5)), 1.0)
    for k, node in enumerate(nodes.centres_xy()):
        err = np.abs(crops[k].astype(float) - truth(pixel_centres(node, w.grid.tile_m, 24)))
        assert err.mean() < 0.8 and err.max() < 4.0
        assert np.abs(crops[k].astype(int) - w.render_aerial(node, w.grid.tile_m, 24)).max() <= 2


def test_render_map_mosaic(area):
    path, _, _ = area
    w = RealWorld.open(path)
    m = w.render_map(64, progress=False)
    assert m.shape == (48, 64, 3)
    b = w.grid.bounds
    centre = np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])
    u_x = (np.arange(64) + 0.5) / 64 * w.grid.width_m + b[0]
    u_y = b[3] - (np.arange(48) + 0.5) / 48 * w.grid.height_m
    xx, yy = np.meshgrid(u_x, u_y)
    err = np.abs(m.astype(float) - truth(np.stack([xx, yy], -1)))
    assert err.mean() < 1.5, centre
    assert np.array_equal(w.render_map(64, progress=False), m)  # from the on-disk cache


def test_routes_and_panoramas(area):
    path, plan, api = area
    w0 = RealWorld.open(path)
    xy = w0.grid.center_xy(np.array([[0, 0], [0, 1], [1, 1]]))
    latlon = plan.frame.latlon_of_xy(xy)
    fetch_route(
        latlon,
        path / "routes" / "loop",
        api,
        plan.frame,
        n_headings=4,
        view_px=16,
        pano_hw=(8, 16),
        progress=False,
    )
    w = RealWorld.open(path)
    r = w.route("loop")
    np.testing.assert_allclose(r.xy, xy, atol=0.02)  # lat/lon go over the wire with 7 decimals
    assert r.length_m == pytest.approx(180.0, abs=0.05) and r.spacing_m == pytest.approx(
        90.0, abs=0.03
    )
    assert (
        isinstance(r, Route) and r.steps == 2 and r.length_m == pytest.approx(r.steps * r.spacing_m)
    )
    pano = w.render_panorama(xy[1] + [0.5, 0.0], size=(8, 32))
    assert pano.shape == (8, 32, 3)
    with pytest.raises(RealWorldError, match="no fetched panorama within 2.0 m"):
        w.render_panorama(xy[1] + [30.0, 0.0])
    with pytest.raises(RealWorldError, match="no route 'other'.*fetched routes: \\['loop'\\]"):
        w.route("other")
    s = w.sample_street_xy(50, np.random.default_rng(0))
    assert {tuple(p) for p in s} == {tuple(p) for p in r.xy}


def test_errors_point_to_the_fix(area, tmp_path, monkeypatch):
    path, _, _ = area
    w = RealWorld.open(path)
    with pytest.raises(PairsNotAvailable, match="wag train --data vigor"):
        w.pair_dataset("train", 10)
    with pytest.raises(NotImplementedError):
        w.pair_dataset("train", 10)
    with pytest.raises(RealWorldError, match="localisation database only"):
        w.tile_indices_of_split("train")
    (path / "tiles" / "3_4.png").unlink()
    with pytest.raises(RealWorldError, match="1 of 12 tiles are not cached.*wag data fetch-tiles"):
        RealWorld.open(path)
    with pytest.raises(RealWorldError, match="tiles.json does not exist"):
        RealWorld.open(tmp_path / "nowhere")
    monkeypatch.setenv("WAG_DATA", str(tmp_path))
    assert resolve_area("real:chicago") == tmp_path / "real" / "chicago"
    assert resolve_area(f"real:{path}") == path


def test_embedding_code_accepts_a_real_world(area, tmp_path):
    """``wag.nn.embed.embed_tiles`` on the fetched area, against a direct forward pass of its
    tiles."""
    import torch

    from wag.nn.embed import embed_tiles
    from wag.nn.model import ModelConfig, SiameseNet, to_input

    path, _, _ = area
    w = RealWorld.open(path)
    torch.manual_seed(0)
    model = SiameseNet(
        ModelConfig(
            backbone="small",
            channels=(8, 8, 16, 16),
            heads=2,
            dim=16,
            aerial_px=32,
            pano_hw=(16, 64),
        )
    ).eval()
    emb, meta = embed_tiles(
        w, model, size_px=32, cache_dir=tmp_path / "emb", progress=False, batch=5
    )
    assert emb.shape == (12, 16) and meta["world_version"] == w.version
    with torch.no_grad():
        direct = model.embed_aerial(
            to_input(np.stack([w.render_tile(i, j, 32) for i in range(3) for j in range(4)]))
        )
    np.testing.assert_allclose(emb, direct.numpy(), atol=1e-5)
    again, _ = embed_tiles(
        w, model, size_px=32, cache_dir=tmp_path / "emb", progress=False
    )  # from the cache
    np.testing.assert_array_equal(again, emb)


def test_experiment_runs_on_a_real_world(area, tmp_path, monkeypatch):
    """A paper experiment (the Singapore settings) runs end to end on a fetched area and route,
    with ``load_world`` dispatching ``real:PATH`` to :func:`wag.world.open_real_world`."""
    import torch

    import wag.world
    from wag.experiments.runner import run_experiment
    from wag.nn.checkpoint import save_checkpoint
    from wag.nn.model import ModelConfig, SiameseNet
    from wag.system.presets import make_config

    path, plan, api = area
    w0 = RealWorld.open(path)
    xy = w0.grid.center_xy(np.array([[0, 0], [0, 1], [1, 1], [1, 2], [2, 2]]))
    fetch_route(
        plan.frame.latlon_of_xy(xy),
        path / "routes" / "loop",
        api,
        plan.frame,
        view_px=16,
        pano_hw=(16, 64),
        progress=False,
    )
    torch.manual_seed(0)
    model = SiameseNet(
        ModelConfig(
            backbone="small",
            channels=(8, 8, 16, 16),
            heads=2,
            dim=16,
            aerial_px=32,
            pano_hw=(16, 64),
        )
    )
    ckpt = save_checkpoint(tmp_path / "tiny.pt", model, {"epoch": 0, "preset": "test"})
    assert isinstance(
        wag.world.load_world(f"real:{path}"), RealWorld
    )  # load_world dispatches real: names
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    conf = make_config(
        "singapore",
        "wag",
        {
            "world": {"preset": f"real:{path}"},
            "route": "loop",
            "n_particles": 2000,
            "system": {"checkpoint": str(ckpt)},
        },
    )
    summary = json.loads(
        run_experiment(conf, 0, tmp_path / "runs", rerun=False, progress=False).read_text()
    )
    assert summary["route"]["n_points"] == 5
    assert summary["provenance"]["tile_embeddings"]["n_tiles"] == 12
    assert summary["provenance"]["world"]["version"] == w0.version
    m = summary["metrics"]
    assert all(np.isfinite(v) for v in m.values() if isinstance(v, float))
