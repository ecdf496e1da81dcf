"""wag.world renderers: determinism, tile geometry, panorama geometry, cross-view agreement,
datasets, streaming and the memory bound. Kept small: a handful of chunks per world."""

import math
import subprocess
import sys

import numpy as np
import pytest

from wag.data.pairs import PairDataset
from wag.geo import POSITIVE
from wag.world import load_world, render_tile
from wag.world import vocab as V
from wag.world.colour import FACADE_RGB
from wag.world.panorama import _SKY_HORIZON, cast, pano_angles


@pytest.fixture(scope="module")
def chicago0():
    """Chicago with identical captures (exact colours)."""
    return load_world("chicago", seed=0, difficulty=0.0)


def _central_sg(w, n, seed):
    xy = w.sample_street_xy(8 * n, np.random.default_rng(seed), None)
    return xy[(np.abs(xy - 720.0) < 300.0).all(axis=1)][:n]  # keeps to the four grid chunks


def test_determinism_same_seed_identical_other_seed_differs(singapore):
    other = load_world("singapore", seed=0)
    xy = _central_sg(singapore, 2, 0)
    for k, p in enumerate(xy):
        assert np.array_equal(
            singapore.render_panorama(p, capture=k), other.render_panorama(p, capture=k)
        )
    for i, j in ((3, 4), (10, 12)):
        assert np.array_equal(singapore.render_tile(i, j), other.render_tile(i, j))
    seed1 = load_world("singapore", seed=1)
    assert not np.array_equal(singapore.render_tile(8, 8), seed1.render_tile(8, 8))
    assert not np.array_equal(singapore.render_panorama(xy[0]), seed1.render_panorama(xy[0]))
    assert singapore.render_tile(8, 8).dtype == np.uint8


def _yellow(px: np.ndarray) -> np.ndarray:
    px = px.astype(int)
    return (
        (px[..., 0] > 150)
        & (px[..., 1] > 120)
        & (px[..., 2] < 120)
        & (px[..., 0] - px[..., 2] > 80)
    )


def test_tile_covers_exactly_its_bounds(chicago0):
    w, g = chicago0, chicago0.grid
    # the double-yellow centre line of the N-S arterial x = 5600 m (every 800 m), in tile
    # column j = 93 (x in [5580, 5640)): pixel column (5600 - 5580) / 0.9375 = 21.3 -> 21
    i, j = 134, 93  # rows: y in (7260, 7320], away from E-W streets
    x0, y0, x1, y1 = g.tile_bounds((i, j))
    assert (x0, x1) == (5580.0, 5640.0)
    assert w.surface_class_at(np.array([[5600.0, 7290.0]]))[0] == V.MARK_Y
    tile = render_tile(w, g, i, j, 64)
    assert tile.shape == (64, 64, 3)
    assert _yellow(tile[:, 21]).all()
    assert not _yellow(tile[:, 18]).any() and not _yellow(tile[:, 24]).any()
    # the E-W arterial y = 8000 m in tile row i = 122 (y in (7980, 8040]): pixel row 42
    tile = w.render_tile(122, 102)
    assert _yellow(tile[42]).all()
    assert not _yellow(tile[39]).any() and not _yellow(tile[45]).any()
    # the same tile through the generic window renderer and at 10x the resolution
    assert np.array_equal(w.render_tile(134, 93), w.render_aerial(g.center_xy((134, 93)), 60.0, 64))
    fine = w.render_tile(134, 93, 640)
    assert fine.shape == (640, 640, 3)
    col = int((5600.0 - 5580.0) / (60.0 / 640))  # 213
    assert _yellow(fine[:, col]).mean() > 0.95
    assert not _yellow(fine[:, col - 9]).any() and not _yellow(fine[:, col + 9]).any()


def test_cast_matches_brute_force():
    rng = np.random.default_rng(3)
    W, K, H = 16, 40, 20
    d = np.geomspace(0.6, 200.0, K)
    height = np.where(rng.random((W, K)) < 0.15, rng.uniform(0, 40, (W, K)), 0.0).astype(np.float32)
    tree = (height > 0) & (rng.random((W, K)) < 0.4)
    _, el = pano_angles((H, W), 45.0)
    k_hit, is_tree = cast(height, tree, d, el, 2.5)
    for w in range(W):
        for r in range(H):
            want, want_tree = K, False
            for k in range(K):  # march: the first sample the ray at elevation el[r] is under
                z = 2.5 + d[k] * math.tan(el[r])
                if tree[w, k] and el[r] > 0 and 0.45 * height[w, k] <= z <= height[w, k]:
                    want, want_tree = k, True  # under a crown's canopy
                    break
                if z <= (0.0 if tree[w, k] else height[w, k]):  # a solid surface (crowns: ground)
                    want = k
                    break
            assert (k_hit[w, r], is_tree[w, r]) == (want, want_tree), (w, r)


def test_panorama_shows_known_building_at_its_azimuth():
    w = load_world("chicago", 0, difficulty=0.0, overrides={"render": {"windows": False}})
    x0, y0, x1, y1 = w.grid.bounds
    core = (x0 + 0.78 * (x1 - x0), y0 + 0.62 * (y1 - y0))
    lay = w.local_layers(core, 300.0)
    # the tallest building near the core, then a street point 20-60 m from its footprint
    tall = np.argwhere((lay.cls == V.BUILDING) & (lay.height == lay.height.max()))
    r, c = tall[len(tall) // 2]
    obj, mat, h = lay.obj[r, c], int(lay.mat[r, c]), float(lay.height[r, c])
    foot = np.argwhere((lay.cls == V.BUILDING) & (lay.obj == obj) & (lay.height == h))
    fx = lay.x0 + (lay.gc0 + foot[:, 1] + 0.5) * lay.res
    fy = lay.y1 - (lay.gr0 + foot[:, 0] + 0.5) * lay.res
    centre = np.array([fx.mean(), fy.mean()])
    cand = w.sample_street_xy(4000, np.random.default_rng(0), None)
    cand = cand[np.linalg.norm(cand - centre, axis=1) < 90]
    assert len(cand), "no street near the tallest building"
    H, W = 64, 256
    _, el = pano_angles((H, W), 45.0)
    row = 3  # elevation ~ 40 deg: above street trees, below the tower top
    for p in cand:
        az = math.atan2(centre[0] - p[0], centre[1] - p[1]) % (2 * math.pi)  # clockwise from north
        col = int(round(az / (2 * math.pi) * W)) % W
        a = 2 * math.pi * col / W
        # brute-force march (0.2 m steps) along this column's ray at this row's elevation
        hit = None
        for s in np.arange(0.6, 300.0, 0.2):
            q = p + s * np.array([math.sin(a), math.cos(a)])
            cls_, hh, _, oo = lay.at(np.array([q[0]]), np.array([q[1]]))
            if hh[0] >= 2.5 + s * math.tan(el[row]) and cls_[0] != V.TREE:
                hit = int(oo[0])
                break
        if hit == obj:
            break
    else:
        pytest.fail("no clear line of sight to the tallest building")
    pano = w.render_panorama(p, (H, W), capture=0)
    px = pano[row, col].astype(float) / 255.0
    chroma = px / px.sum()
    fam = FACADE_RGB / FACADE_RGB.sum(axis=1, keepdims=True)
    dist = np.linalg.norm(fam - chroma, axis=1)
    # How far the pixel's chromaticity can sit from its material's. Capture 0 at difficulty 0 is
    # an identity camera, so the pixel is round(255 (a F + f H)) (wag.world.panorama: _facades,
    # then the fog): F the facade colour, a = tone * lam * (1 - f) >= 0.84 * 0.58 * (1 - f), H
    # the horizon colour, f = 1 - exp(-d / 900) the fog at the renderer's hit distance d. The
    # march meets the facade in (s - 0.2, s]; the renderer's samples are geomspace(0.6, range, K),
    # a ratio q apart, so its first sample inside the building is at d <= q^2 s (two samples
    # past the facade: a few metres; the tower is some 50 m across). The chromaticity of a F + f H
    # lies on the segment from F's to H's, beta = f sum(H) / (a sum(F) + f sum(H)) along it;
    # rounding moves each channel by <= e = 0.5 / 255 and the chromaticity by <= max over the
    # cube's corners of |v - c sum(v)| / (sum(px) - 3 e), c the pixel's (a convex function peaks
    # at a corner). A wrong material closer than this one lies within twice the bound of its
    # colour (the triangle inequality): a twin that 8 bits cannot tell apart. Measured: 0.0014
    # of a bound 0.0041 (concrete, s = 15.4 m).
    cap, r = w.capture(0), w.config["render"]
    assert cap.exposure == cap.gamma == 1 and cap.haze == cap.noise_std == 0
    assert tuple(cap.gain) == (1, 1, 1)
    q = (float(r["pano_range_m"]) / 0.6) ** (1 / (int(r["pano_samples"]) - 1))
    f = 1 - math.exp(-(q**2) * s / 900.0)
    sky_h = _SKY_HORIZON.astype(float)
    fac = FACADE_RGB[mat].astype(float)
    beta = f * sky_h.sum() / (0.84 * 0.58 * (1 - f) * fac.sum() + f * sky_h.sum())
    e = 0.5 / 255.0 + 1e-6  # the rounding, and float32's ulp of 255 x
    corners = e * np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
    quant = np.linalg.norm(corners - chroma * corners.sum(1, keepdims=True), axis=1).max()
    bound = beta * np.linalg.norm(sky_h / sky_h.sum() - fam[mat]) + quant / (px.sum() - 3 * e)
    assert dist[mat] <= bound, (mat, dist.round(4), bound)
    assert h > 2.5 + 30 * math.tan(el[row])
    # 180 degrees away the view is something else (street, other buildings or sky)
    assert not np.array_equal(pano[row, (col + W // 2) % W], pano[row, col])


def test_panorama_conventions_lake_east(chicago0):
    w = chicago0
    f = w.features
    y = 6000.0
    xs = float(f.shore_x(np.array(y))) - f.drive_d  # on the lakefront drive
    pano = w.render_panorama((xs, y), (64, 256), capture=0).astype(int)
    lower = slice(32, 33)  # just below the horizon: ground ~200 m away
    east, west = pano[lower, 64 - 4 : 64 + 4], pano[lower, 192 - 4 : 192 + 4]
    assert (east[..., 2] > east[..., 0] + 15).mean() > 0.8  # water, blue
    assert (west[..., 2] > west[..., 0] + 15).mean() < 0.2


def test_cross_view_colour_agreement(singapore):
    w = singapore
    xy = _central_sg(w, 120, 11)
    pf, af = [], []
    for k, p in enumerate(xy):
        pano = w.render_panorama(p, (64, 256), capture=k % w.n_ground).astype(float)
        aer = w.render_aerial(p, w.grid.tile_m, 64).astype(float)
        for img, out in ((pano[32:], pf), (aer, af)):
            v = img.reshape(-1, 3)
            green = ((v[:, 1] > 1.05 * v[:, 0]) & (v[:, 1] > 1.05 * v[:, 2])).mean()  # vegetation
            blue = (v[:, 2] / (v.sum(axis=1) + 1.0)).mean()  # blue chromaticity
            out.append([green, blue, v.mean(axis=1).std()])  # and contrast
    pf, af = np.array(pf), np.array(af)

    def corr(a, b):
        a = (a - a.mean(0)) / (a.std(0) + 1e-9)
        b = (b - b.mean(0)) / (b.std(0) + 1e-9)
        return (a * b).mean(0).mean()

    matched = corr(pf, af)
    rng = np.random.default_rng(0)
    shuffled = np.array([corr(pf, af[rng.permutation(len(af))]) for _ in range(200)])
    assert matched > 0.2
    assert matched > np.quantile(shuffled, 0.99)


def test_difficulty_zero_ground_captures_identical_and_default_differs(singapore):
    easy = load_world("singapore", 0, difficulty=0.0)
    p = _central_sg(easy, 1, 2)[0]
    assert np.array_equal(easy.render_panorama(p, capture=0), easy.render_panorama(p, capture=3))
    assert not np.array_equal(
        singapore.render_panorama(p, capture=0), singapore.render_panorama(p, capture=3)
    )
    assert not np.array_equal(singapore.render_aerial(p, 90.0, 64), easy.render_aerial(p, 90.0, 64))


def test_pair_dataset_semantics(singapore):
    w = singapore
    ds = w.pair_dataset("train", 12, aerial_px=64, pano_size=(32, 128), seed=4)
    assert isinstance(ds, PairDataset) and len(ds) == 12 and ds.footprint_m == 90.0
    for k in range(len(ds)):
        s = ds[k]
        assert s.ground.shape == (32, 128, 3) and s.aerial_pos.shape == (64, 64, 3)
        assert np.array_equal(s.xy, ds.locations_xy[k])
        assert np.array_equal(s.aerial_pos, w.render_aerial(s.xy, 90.0, 64))
        off = np.abs(s.semi_offset_xy)
        assert off.max() >= 90.0 / 4 and off.max() < 90.0 / 2  # semi-positive ring
        centre = s.xy - s.semi_offset_xy
        assert np.array_equal(s.aerial_semi, w.render_aerial(centre, 90.0, 64))
        if w.grid.classify(s.xy[None])[0] != POSITIVE:  # semi in its own tile: that tile
            assert np.allclose(centre, w.grid.center_xy_of_index(w.grid.index_of_xy(s.xy[None])[0]))
    again = w.pair_dataset("train", 12, aerial_px=64, pano_size=(32, 128), seed=4)
    assert np.array_equal(again[5].ground, ds[5].ground) and again[5].key == ds[5].key
    assert sorted(ds.chunk_order().tolist()) == list(range(12))


def test_iter_tiles_streams_the_same_tiles(singapore):
    idx = np.array([255, 0, 17, 130, 64, 65])
    seen = {}
    for ii, imgs in singapore.iter_tiles(indices=idx, batch=4):
        assert len(ii) <= 4 and imgs.shape[1:] == (64, 64, 3)
        for k, im in zip(ii, imgs):
            seen[int(k)] = im
    assert sorted(seen) == sorted(idx.tolist())
    for k in idx:
        i, j = divmod(int(k), 16)
        assert np.array_equal(seen[int(k)], singapore.render_tile(i, j))
    par = dict(
        (int(k), im)
        for ii, imgs in singapore.iter_tiles(indices=idx, batch=8, workers=2)
        for k, im in zip(ii, imgs)
    )
    assert all(np.array_equal(par[k], seen[k]) for k in seen)
    small = next(singapore.iter_tiles(32, indices=idx[:2]))[1]
    assert small.shape == (2, 32, 32, 3)
    assert list(singapore.iter_tiles(indices=np.array([], dtype=np.int64))) == []
    with pytest.raises(ValueError, match="tile indices"):
        next(singapore.iter_tiles(indices=np.array([256])))


def test_memory_stays_bounded_while_streaming():
    """Streaming many Chicago chunks through a small cache keeps peak RSS flat (the city is
    never held whole): peak after 8 chunks stays close to the peak after 3, and far under 4 GB.

    Peak RSS is the child's own ``VmHWM`` (``ru_maxrss`` would carry over the forking pytest
    process's high-water mark across ``exec`` on Linux)."""
    code = (
        "import numpy as np\n"
        "from wag.world import load_world\n"
        "def hwm():\n"
        "    line = [s for s in open('/proc/self/status') if s.startswith('VmHWM')][0]\n"
        "    return int(line.split()[1])\n"
        "w = load_world('chicago', 0, overrides={'render': "
        "{'cache_chunks': 2, 'cache_orthos': 2}})\n"
        "peaks = []\n"
        "for n, (ii, imgs) in enumerate(w.iter_tiles(indices=np.concatenate("
        "[np.arange(256 * 16 * k, 256 * 16 * k + 16) for k in range(8)]), batch=16)):\n"
        "    peaks.append(hwm())\n"
        "print(peaks[2], peaks[-1])\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=900
    )
    a, b = (int(v) for v in out.stdout.split())
    assert b < a + 150_000, (a, b)  # kB: no growth with the number of chunks
    assert b < 4_000_000


def test_manifest_digests_match_the_generator():
    """data_manifest.yaml records a checksum of a fixed rendered sample per world: a change of
    the generator that alters pixels must bump GENERATOR_VERSION and refresh the manifest."""
    import hashlib

    from wag.data.manifest import load_manifest, verify_entry
    from wag.world.config import GENERATOR_VERSION, PRESETS
    from wag.world.digest import sample_bytes

    m = load_manifest()
    for preset in PRESETS:  # the two experiment cities and the training styles
        entry = m.entry(f"world-{preset}")
        assert entry.extra["generator"] == GENERATOR_VERSION
        status = verify_entry(entry, m)
        assert all(s.ok for s in status), [s.message() for s in status]
        data = sample_bytes(preset)
        assert data.startswith(GENERATOR_VERSION.encode())
        assert hashlib.sha256(data).hexdigest() == entry.files[0].sha256


def test_render_map_is_the_downsampled_tiles(singapore):
    m = singapore.render_map(256)
    assert m.shape == (256, 256, 3) and m.dtype == np.uint8
    for i, j in ((0, 0), (7, 9), (15, 15)):  # 64 px tiles -> 16 px: 4 x 4 local means
        t = singapore.render_tile(i, j).astype(float).reshape(16, 4, 16, 4, 3).mean(axis=(1, 3))
        assert np.abs(m[16 * i : 16 * i + 16, 16 * j : 16 * j + 16] - t).max() <= 1.0
    with pytest.raises(ValueError, match="size_px"):
        singapore.render_map(8000)


def test_cli_world_info(capsys):
    from wag.cli import main

    assert main(["world", "info", "singapore", "--no-routes", "--json"]) == 0
    import json

    info = json.loads(capsys.readouterr().out)
    assert info["grid"]["rows"] == 16 and info["version"].startswith("wag-world-")
    assert info["split_tiles"]["test"] == 36 and set(info["captures"]) == {
        "aerial",
        "0",
        "1",
        "2",
        "3",
    }
