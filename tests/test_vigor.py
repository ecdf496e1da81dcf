"""The VIGOR loader on a tiny fixture written in VIGOR's exact layout and split-file format
(``fakes.build_vigor``, the ``vigor`` fixture of ``conftest.py``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fakes import LATTICE, PANOS, TEST, TRAIN, build_vigor
from PIL import Image

from wag.data.pairs import PairDataset
from wag.data.vigor import CITIES, METERS_PER_PIXEL, VigorDataset, VigorError


def _read(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"))


def test_offsets_become_positions_in_metres(vigor):
    root, truth = vigor
    ds = VigorDataset(root, "train", "same", semi_index=0)
    assert isinstance(ds, PairDataset)
    assert len(ds) == 4 * len(TRAIN)
    for k, rec in enumerate(ds.records):
        p = truth[rec.city]["panos"].index(rec.pano)
        _, _, ro, co = PANOS[p]
        mpp = METERS_PER_PIXEL[rec.city]
        # location sits at row 320 + ro (rows grow south) and column 320 - co (columns grow east)
        expected = np.array([-co * mpp, -ro * mpp])
        np.testing.assert_allclose(ds.satellite_offsets_xy(k)[0], expected, atol=1e-5)
        # ... which agrees with the lat/lon in the file names, within the spherical-vs-ellipsoid
        # error
        centre = ds.satellite_centers_xy(k)[0]
        np.testing.assert_allclose(
            ds.locations_xy[k] - centre, expected, atol=0.02 * np.abs(expected).max() + 0.05
        )
        s = ds[k]
        np.testing.assert_allclose(s.semi_offset_xy, ds.satellite_offsets_xy(k)[1], atol=1e-12)
        np.testing.assert_allclose(s.xy - ds.satellite_centers_xy(k)[1], s.semi_offset_xy, atol=0.5)
        assert s.footprint_m == pytest.approx(640 * mpp)


def test_hand_worked_example_chicago_first_panorama(vigor):
    root, truth = vigor
    ds = VigorDataset(root, "train", "same", cities=["Chicago"], semi_index=0)
    # 100 px south and 50 px east of the positive's centre at 0.111262 m/px
    np.testing.assert_allclose(
        ds.satellite_offsets_xy(0)[0], [50 * 0.111262, -100 * 0.111262], atol=1e-5
    )


def test_positives_and_semi_positives_follow_the_split_file(vigor):
    root, truth = vigor
    for semi in (0, 1, 2):
        ds = VigorDataset(root, "test", "same", semi_index=semi)
        for k, rec in enumerate(ds.records):
            fields = truth[rec.city]["lines"][truth[rec.city]["panos"].index(rec.pano)].split()
            sat_dir = root / rec.city / "satellite"
            s = ds[k]
            np.testing.assert_array_equal(s.aerial_pos, _read(sat_dir / fields[1]))
            np.testing.assert_array_equal(
                s.aerial_semi, _read(sat_dir / fields[1 + 3 * (semi + 1)])
            )
            # north (the files' centre column) comes to column 0
            np.testing.assert_array_equal(
                s.ground, np.roll(_read(root / rec.city / "panorama" / fields[0]), -16, axis=1)
            )
            imgs, offs = ds.semi_positives(k)
            for m in range(3):
                np.testing.assert_array_equal(imgs[m], _read(sat_dir / fields[1 + 3 * (m + 1)]))
                mpp = METERS_PER_PIXEL[rec.city]
                np.testing.assert_allclose(
                    offs[m],
                    [-float(fields[3 + 3 * (m + 1)]) * mpp, -float(fields[2 + 3 * (m + 1)]) * mpp],
                )


def test_random_semi_choice_is_seeded_and_covers_all_three(vigor):
    root, _ = vigor
    a = VigorDataset(root, "train", "cross", seed=3)
    b = VigorDataset(root, "train", "cross", seed=3)
    picks = []
    for epoch in range(12):
        a.set_epoch(epoch)
        b.set_epoch(epoch)
        for k in range(len(a)):
            assert a._semi_choice(k) == b._semi_choice(k)
            picks.append(a._semi_choice(k))
    assert set(picks) == {0, 1, 2}
    s = a[0]
    imgs, _ = a.semi_positives(0)
    assert any(np.array_equal(s.aerial_semi, im) for im in imgs)


def test_protocols_select_the_right_cities_and_files(vigor):
    root, _ = vigor
    cities = lambda ds: sorted({r.city for r in ds.records})  # noqa: E731
    same_tr, same_te = VigorDataset(root, "train", "same"), VigorDataset(root, "test", "same")
    assert cities(same_tr) == cities(same_te) == sorted(CITIES)
    assert len(same_tr) == 4 * len(TRAIN) and len(same_te) == 4 * len(TEST)
    assert not {r.pano for r in same_tr.records} & {r.pano for r in same_te.records}
    cross_tr, cross_te = VigorDataset(root, "train", "cross"), VigorDataset(root, "test", "cross")
    assert cities(cross_tr) == ["NewYork", "Seattle"]
    assert cities(cross_te) == ["Chicago", "SanFrancisco"]
    assert len(cross_tr) == len(cross_te) == 2 * len(PANOS)  # every panorama of those cities
    with pytest.raises(VigorError, match="not in the cross-area train split"):
        VigorDataset(root, "train", "cross", cities=["Chicago"])
    # samples of different cities are far apart for a batch sampler
    xy = same_tr.locations_xy
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    city = np.array([r.city for r in same_tr.records])
    assert d[city[:, None] != city[None]].min() > 1e5
    assert d[city[:, None] == city[None]].max() < 200


def test_resizing(vigor):
    root, _ = vigor
    s = VigorDataset(root, "test", "same", ground_size=(8, 20), aerial_size=12)[0]
    assert s.ground.shape == (8, 20, 3) and s.aerial_pos.shape == s.aerial_semi.shape == (12, 12, 3)
    assert s.ground.dtype == s.aerial_pos.dtype == np.uint8


def test_missing_split_file(vigor):
    root, _ = vigor
    (root / "splits" / "Seattle" / "same_area_balanced_test.txt").unlink()
    with pytest.raises(VigorError, match=r"Seattle/same_area_balanced_test\.txt does not exist"):
        VigorDataset(root, "test", "same")
    (root / "splits" / "Chicago" / "satellite_list.txt").unlink()
    with pytest.raises(VigorError, match=r"Chicago/satellite_list\.txt does not exist"):
        VigorDataset(root, "test", "cross")


def test_line_with_wrong_number_of_fields(vigor):
    root, truth = vigor
    path = root / "splits" / "NewYork" / "pano_label_balanced.txt"
    lines = truth["NewYork"]["lines"]
    path.write_text("\n".join([lines[0], " ".join(lines[1].split()[:-1]), lines[2]]) + "\n")
    with pytest.raises(
        VigorError, match=r"pano_label_balanced\.txt:2: expected 13 space-separated fields.*got 12"
    ):
        VigorDataset(root, "train", "cross")


def test_bad_names_and_numbers(vigor):
    root, truth = vigor
    path = root / "splits" / "Seattle" / "same_area_balanced_train.txt"
    f = truth["Seattle"]["lines"][0].split()
    path.write_text(" ".join([f[0].replace(",.jpg", ".jpg")] + f[1:]) + "\n")
    with pytest.raises(VigorError, match=r"train\.txt:1: panorama file name"):
        VigorDataset(root, "train", "same")
    path.write_text(" ".join(f[:2] + ["north"] + f[3:]) + "\n")
    with pytest.raises(VigorError, match=r"train\.txt:1: offsets"):
        VigorDataset(root, "train", "same")


def test_unreadable_image_names_file_and_line(vigor):
    root, truth = vigor
    ds = VigorDataset(root, "test", "same", cities=["SanFrancisco"], semi_index=0)
    fields = truth["SanFrancisco"]["lines"][TEST[0]].split()
    bad = root / "SanFrancisco" / "satellite" / fields[1]
    bad.write_bytes(bad.read_bytes()[:40])  # truncated PNG
    with pytest.raises(
        VigorError, match=rf"same_area_balanced_test\.txt:1: image .*{fields[1]} cannot be read"
    ):
        ds[0]
    (root / "SanFrancisco" / "panorama" / fields[0]).unlink()
    with pytest.raises(VigorError, match=r"test\.txt:1: image .* does not exist"):
        ds.ground(0)


def test_database(vigor):
    root, truth = vigor
    ds = VigorDataset(root, "test", "same")
    paths, xy = ds.database("Chicago")
    assert [p.name for p in paths] == truth["Chicago"]["sats"]
    stride = (
        320 * METERS_PER_PIXEL["Chicago"]
    )  # the lattice: column c east, row r south of the first
    expected = [[stride * c, -stride * r] for r in range(LATTICE) for c in range(LATTICE)]
    np.testing.assert_allclose(
        xy - xy[0], expected, atol=0.4
    )  # the fixture uses a sphere: 0.3 % off


# ---------------------------------------------------------------------------------------------
# VIGOR's Chicago as a world, and the network on the fixture
# ---------------------------------------------------------------------------------------------


def test_vigor_city_as_a_world(vigor):
    from wag.world import open_real_world
    from wag.world.real_vigor import VigorWorld

    root, truth = vigor
    w = open_real_world(f"vigor:{root}")
    assert isinstance(w, VigorWorld) and w.name == "vigor:Chicago"
    fp = 640 * METERS_PER_PIXEL["Chicago"]
    # even lattice points make whole-image tiles that abut: a 2 x 2 grid over the 3 x 3 lattice
    assert (w.grid.rows, w.grid.cols) == (2, 2) and w.grid.tile_m == pytest.approx(fp)
    sat_dir = root / "Chicago" / "satellite"
    names = truth["Chicago"]["sats"]
    for (i, j), (r, c) in {(0, 0): (0, 0), (0, 1): (0, 2), (1, 0): (2, 0), (1, 1): (2, 2)}.items():
        img = w.render_tile(i, j, 32)  # fixture images are 32 px: the tile is the image itself
        diff = np.abs(img.astype(int) - _read(sat_dir / names[r * LATTICE + c]).astype(int))
        assert diff.max() <= 1, (i, j)
    np.testing.assert_array_equal(w.tile_indices_of_split("test"), [0, 1, 2, 3])
    half = VigorWorld(root, "Chicago", tile_m=fp / 2)
    assert (half.grid.rows, half.grid.cols) == (3, 3)
    centre_img = _read(sat_dir / names[4]).astype(float)
    got = half.render_tile(1, 1, 16).astype(float)  # the central half of the middle image
    err = np.abs(got - centre_img[8:24, 8:24]).mean()
    assert (
        err < 0.25 * np.abs(got - centre_img[8:24, 9:25]).mean()
        and err < 0.25 * np.abs(got - centre_img[9:25, 8:24]).mean()
    )
    # panoramas at their file-name locations; queries land on positive and semi-positive tiles
    xy = w.sample_street_xy(30, np.random.default_rng(0))
    kinds = set(w.grid.classify(xy).tolist())
    assert kinds == {1, 2}
    p = w.render_panorama(w.pano_xy[0], size=(16, 32))
    np.testing.assert_array_equal(
        p, np.roll(_read(root / "Chicago" / "panorama" / truth["Chicago"]["panos"][0]), -16, 1)
    )
    with pytest.raises(ValueError, match="no fetched panorama within"):
        w.render_panorama(w.pano_xy[0] + [30.0, 0.0])
    with pytest.raises(ValueError, match="tile_m for VIGOR Chicago must be"):
        VigorWorld(root, "Chicago", tile_m=60.0)
    # VIGOR Seattle's 0.100817 m/px gives a 32.3 m half-footprint lattice; Chicago's names put
    # there do not fit
    (root / "splits" / "Seattle" / "satellite_list.txt").write_text("\n".join(names) + "\n")
    with pytest.raises(
        ValueError, match=r"not on a lattice of half their footprint \(median spacing 35\.\d m"
    ):
        VigorWorld(root, "Seattle")


def test_wag_train_data_vigor_then_embed_and_retrieval(vigor, tmp_path, monkeypatch, capsys):
    """``wag train tiny --data vigor --root PATH`` runs a tiny training on the fixture; the network
    then embeds VIGOR Chicago's tiles (against a direct forward pass) and ranks its panoramas."""
    import torch

    from wag.cli import main
    from wag.nn.checkpoint import load_checkpoint
    from wag.nn.embed import embed_panoramas, embed_tiles
    from wag.nn.evaluate import evaluate_retrieval
    from wag.nn.model import to_input
    from wag.world.real_vigor import VigorWorld

    root, _ = vigor
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    out = tmp_path / "run"
    sets = [
        "data.aerial_px=32",
        "data.pano_hw=[16,64]",
        "data.n_val=4",
        "optim.epochs=1",
        "optim.batch_size=4",
        "device=cpu",
        "threads=1",
    ]
    argv = [
        "train",
        "tiny",
        "--data",
        "vigor",
        "--root",
        str(root),
        "--out",
        str(out),
        "--no-progress",
    ]
    assert main(["train", "tiny", "--data", "vigor", "--out", str(out)]) == 2  # --root is required
    assert "--data vigor needs --root" in capsys.readouterr().err
    assert main(argv + [a for s in sets for a in ("--set", s)]) == 0
    model, meta = load_checkpoint(out / "final.pt")
    hist = meta["history"]
    assert len(hist) == 1 and np.isfinite(hist[0]["train_loss"]) and hist[0]["train_loss"] > 0
    assert meta["train_config"]["data"]["source"] == "vigor"
    assert (
        meta["world"]["n_train"] == 8
    )  # the same-area training split of the fixture: 4 cities x 2

    world = VigorWorld(root, "Chicago")
    emb, emeta = embed_tiles(world, model, size_px=32, cache_dir=tmp_path / "emb", progress=False)
    assert emb.shape == (4, model.config.dim)
    tiles = np.stack([world.render_tile(i, j, 32) for i in range(2) for j in range(2)])
    with torch.no_grad():
        model.eval()
        direct = model.embed_aerial(to_input(tiles)).numpy()
    np.testing.assert_allclose(emb, direct, atol=1e-5)
    res, stats = evaluate_retrieval(world, model, "test", n_per_kind=2, seed=0, progress=False)
    assert set(res) == {"positive", "semi_positive"}
    q = embed_panoramas(model, stats.queries.panos)
    sims = q @ emb.T  # brute force: rank = tiles strictly more similar than the query's own tile
    own = sims[np.arange(len(q)), stats.queries.tile]
    np.testing.assert_array_equal(stats.rank, (sims > own[:, None] + 1e-6).sum(1))


def test_manifest_entry_verifies_on_the_fixture(tmp_path, monkeypatch):
    from wag.data.manifest import load_manifest, verify_entry

    manifest = load_manifest()
    entry = manifest.entry("vigor")
    monkeypatch.setenv("WAG_DATA", str(tmp_path))
    assert {s.status for s in verify_entry(entry, manifest)} == {"missing"}
    build_vigor(tmp_path / "VIGOR")
    assert {s.status for s in verify_entry(entry, manifest)} == {"present"}
