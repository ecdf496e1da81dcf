"""The measurement-model fits (wag.system.fits, Eq. 3-4) of a pose-aware network: its own
measurement over (tile, heading bin) cells, checked against a per-query loop and the closed-form
maximum-likelihood values; panorama networks keep their path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from wag.nn.model import to_input
from wag.nn.pose import PoseModelConfig, PoseNet, embed_tiles_headings, heading_bin
from wag.system import fits as fits_mod

SMALL = dict(channels=(8, 8, 16, 16), heads=2, dim=16)
N_VAL_TILES = 48  # the stand-in validation split: a corner of the real one, kept small


class SmallSplit:
    """A world whose ``val`` split is its first :data:`N_VAL_TILES` validation tiles."""

    def __init__(self, world) -> None:
        self.world = world

    def __getattr__(self, name):
        return getattr(self.world, name)

    def tile_indices_of_split(self, split: str) -> np.ndarray:
        return np.asarray(self.world.tile_indices_of_split(split))[:N_VAL_TILES]


def _net() -> PoseNet:
    torch.manual_seed(0)
    return PoseNet(PoseModelConfig(**SMALL)).eval()


@pytest.fixture()
def pose_fit_setup(chicago, tmp_path, monkeypatch):
    """A tiny random pose network named ``tiny`` with camera fov90, fitted on 3 + 3 queries of
    the small split, every cache under ``tmp_path``."""
    world = SmallSplit(chicago)
    net = _net()
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(fits_mod, "FIT_PAIRS_PER_KIND", 3)
    monkeypatch.setattr(fits_mod, "checkpoint_sha256", lambda name: "cd" * 32)
    monkeypatch.setattr(fits_mod, "fit_worlds", lambda name: [("chicago", 0)])
    monkeypatch.setattr(fits_mod, "world_for", lambda preset, seed=0: world)
    monkeypatch.setattr(fits_mod, "checkpoint_for", lambda name: (net, {"camera": "fov90"}))
    return world, net


def _loop_statistics(world, net, n_per_kind: int) -> dict[str, np.ndarray]:
    """z and d of every query by a loop over its (tile, bin) cells, the tiles embedded from
    their renders (not through the evaluation code)."""
    from wag.nn.evaluate_pose import sample_pose_queries
    from wag.world.camera import Camera

    db = world.tile_indices_of_split("val")
    cam = Camera.from_name("fov90")
    q = sample_pose_queries(world, "val", n_per_kind, 0, cam, db, progress=False)
    tiles = np.stack([world.render_tile(*world.grid.ij_of_index(t)) for t in db])
    emb = embed_tiles_headings(net, tiles).astype(np.float64)  # (N, K, D)
    k = net.config.headings
    z, d = [], []
    with torch.no_grad():
        for img, tile, theta in zip(q.images, q.tile, q.heading_deg, strict=True):
            g = net.embed_ground(to_input(img[None], "cpu"))[0].double().numpy()
            best, own = -np.inf, None
            for r, t in enumerate(db):
                for b in range(k):
                    s = float(emb[r, b] @ g)
                    best = max(best, s)
                    if t == tile and b == int(heading_bin(theta, k)):
                        own = s
            z.append(best - own)
            d.append(np.sqrt(max(0.0, 2.0 - 2.0 * own)))
    return {"z": np.array(z), "dist_true": np.array(d), "heading_deg": q.heading_deg}


def test_pose_fit_matches_a_loop_and_the_closed_form(pose_fit_setup) -> None:
    world, net = pose_fit_setup
    fit = fits_mod.measurement_fit("tiny", progress=False, use_shipped=False)
    stats = fits_mod.validation_pairs(net, [("chicago", 0)], 3, False, camera="fov90")
    want = _loop_statistics(world, net, 3)
    np.testing.assert_allclose(stats["z"], want["z"], atol=2e-5)
    np.testing.assert_allclose(stats["dist_true"], want["dist_true"], atol=2e-5)
    np.testing.assert_array_equal(stats["heading_deg"], want["heading_deg"])
    assert np.all(stats["z"] >= 0) and np.all(stats["rank"] >= 0)
    assert np.all((stats["rank"] == 0) == (stats["z"] == 0))  # the true cell is the best
    z, d = want["z"], want["dist_true"]
    assert fit["source"] == "computed" and fit["camera"] == "fov90" and fit["n_pairs"] == 6
    assert fit["sigma"] == pytest.approx(np.sqrt(np.mean(z**2)), abs=2e-5)
    assert fit["beta"] == pytest.approx(1.0 / np.mean(d), rel=2e-5)
    assert fit["mean_z"] == pytest.approx(z.mean(), abs=2e-5)
    assert fit["mean_d"] == pytest.approx(d.mean(), rel=2e-5)
    assert fit["worlds"] == [["chicago", 0]] and fit["split"] == "val"
    again = fits_mod.measurement_fit("tiny", progress=False, use_shipped=False)
    assert again["source"] == "cache" and again["sigma"] == fit["sigma"]


def test_pose_fit_needs_its_camera(pose_fit_setup, monkeypatch) -> None:
    _, net = pose_fit_setup
    with pytest.raises(ValueError, match="camera"):
        fits_mod.validation_pairs(net, [("chicago", 0)], 3, False)
    monkeypatch.setattr(fits_mod, "checkpoint_for", lambda name: (net, {}))
    with pytest.raises(ValueError, match="meta\\['camera'\\]"):
        fits_mod.measurement_fit("tiny", progress=False, use_shipped=False)


def test_panorama_fits_keep_their_path(tmp_path, monkeypatch) -> None:
    """A panorama network is fitted by the panorama pairs, with no camera; the shipped
    panorama fits record none either."""
    from wag.nn.model import ModelConfig, SiameseNet

    net = SiameseNet(ModelConfig(channels=(8, 8, 16, 16), heads=2, dim=16)).eval()
    assert fits_mod.network_camera(net, {"camera": "fov90"}) is None
    seen = {}

    def pairs(model, worlds, n, progress, queries=None, camera=None):
        seen.update(model=model, camera=camera)
        return {"dist_true": np.array([0.5, 1.5]), "z": np.array([0.0, 0.2])}

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(fits_mod, "checkpoint_sha256", lambda name: "ef" * 32)
    monkeypatch.setattr(fits_mod, "fit_worlds", lambda name: [("chicago", 0)])
    monkeypatch.setattr(fits_mod, "checkpoint_for", lambda name: (net, {}))
    monkeypatch.setattr(fits_mod, "validation_pairs", pairs)
    fit = fits_mod.measurement_fit("pano", progress=False, use_shipped=False)
    assert seen == {"model": net, "camera": None} and "camera" not in fit
    assert fit["beta"] == pytest.approx(1.0) and fit["sigma"] == pytest.approx(np.sqrt(0.02))
    pano = [f for f in fits_mod.shipped_fits().values() if not f["checkpoint"].startswith("rewag")]
    assert pano and all("camera" not in f for f in pano)
