"""Tile databases of real imagery: ``wag embed real:PATH CKPT --out`` and ``wag embed
vigor:ROOT:CITY CKPT --out`` write the same file format as a synthetic world, and a Localizer
steps on them. Tiny fixtures (a fetched fake area, a fake VIGOR folder), a tiny random network."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from wag.cli import main
from wag.localizer import Localizer, Prior, load_tile_database
from wag.nn.embed import embed_tiles
from wag.nn.model import ModelConfig, SiameseNet

CONFIG = ModelConfig(channels=(8, 8, 16, 16), heads=2, dim=16, aerial_px=32, pano_hw=(16, 64))


@pytest.fixture()
def tiny(tmp_path, monkeypatch):
    from wag.nn.checkpoint import save_checkpoint

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    torch.manual_seed(0)
    model = SiameseNet(CONFIG).eval()
    return model, save_checkpoint(tmp_path / "tiny.pt", model, {"epoch": 0, "preset": "test"})


def _check(spec: str, world, model, ckpt, out) -> None:
    assert main(["embed", spec, str(ckpt), "--out", str(out), "--no-progress"]) == 0
    db = load_tile_database(out)
    direct, _ = embed_tiles(world, model, size_px=32, cache_dir=False, progress=False)
    np.testing.assert_allclose(db.embeddings, direct, atol=1e-5)  # the network's own numbers
    assert db.grid == world.grid and db.frame == world.frame
    assert db.meta["world"]["version"] == str(world.version)
    c = world.grid.center_xy(np.array([[0, 0]]))[0]
    loc = Localizer.from_files(
        out, ckpt, prior=Prior.gaussian(c, 30.0), overrides={"n_particles": 200}
    )
    pano = np.random.default_rng(0).integers(0, 256, (40, 160, 3), dtype=np.uint8)
    est = loc.step(pano)
    est = loc.step(pano, (5.0, -5.0))
    assert est.step == 1 and np.all(np.isfinite(est.latlon))
    loc.close()


def test_a_real_area_makes_a_tile_database(area, tiny, tmp_path):
    from wag.world.real import RealWorld

    path, _, _ = area
    model, ckpt = tiny
    _check(f"real:{path}", RealWorld.open(path), model, ckpt, tmp_path / "real.npz")


def test_a_vigor_city_makes_a_tile_database(vigor, tiny, tmp_path):
    from wag.world.real_vigor import VigorWorld

    root, _ = vigor
    model, ckpt = tiny
    _check(f"vigor:{root}:Chicago", VigorWorld(root, "Chicago"), model, ckpt, tmp_path / "v.npz")
