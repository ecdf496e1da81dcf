"""The world's fast paths give exactly what their plain computations give.

Each speed-up of cold rendering (the compact chunk cache, band-limited distance fields, cropped
shadows, vectorised cars, the block cache, the segment minimum of the crown hits) is checked
here against the direct computation it replaces: a brute-force loop, the whole-array evaluation,
or a fresh rasterisation. Bit-exact equality, not a tolerance: no rendered pixel may change
(the manifest digests of ``test_world_render`` check the end result too).
"""

import math

import numpy as np
import pytest

from wag.world import plan as plan_mod
from wag.world import vocab as V
from wag.world.aerial import _draw_cars, shadow_mask
from wag.world.capture import cars_present
from wag.world.chunks import PackedLayers, unique_rows, unpack_layers
from wag.world.colour import CAR_RGB
from wag.world.fields import _seg_dist, _seg_windows, surface_classes
from wag.world.raster import Layers, rasterise


def _lattice(w, cx: float, cy: float, half_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel centres of a base-resolution window around ``(cx, cy)``: a row and a column."""
    xs = cx + (np.arange(-half_px, half_px) + 0.5) * w.res
    ys = cy - (np.arange(-half_px, half_px) + 0.5) * w.res
    return xs[None, :], ys[:, None]


def test_packed_chunk_cache_gives_the_rasterised_layers(chicago):
    """The cache keeps one uint64 per pixel and the car slots (8 bytes a pixel, not 16 with a
    second, packed copy); unpacking gives the rasteriser's arrays bit for bit."""
    ci, cj = 9, 14  # river, rails and diagonals nearby
    lay = rasterise(chicago.plan, chicago.features, chicago.chunk_bounds(ci, cj), chicago.res)
    got = chicago.chunk_layers(ci, cj)
    for name in ("cls", "height", "mat", "obj", "cars"):
        a, b = getattr(lay, name), getattr(got, name)
        assert a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8)), name
    assert got.bounds == lay.bounds and got.res == lay.res
    entry = chicago.chunk(ci, cj)
    H, W = lay.shape
    assert entry.nbytes == 8 * H * W + lay.cars.nbytes
    assert not entry.packed.flags.writeable
    m, n = chicago.margin_px, chicago.chunk_px
    core = chicago.chunk_packed(ci, cj)
    for a, b in zip(unpack_layers(core), (lay.cls, lay.height, lay.mat, lay.obj), strict=True):
        assert np.array_equal(a, b[m : m + n, m : m + n])
    # point look-ups read the same pixels as the unpacked chunk
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = chicago.chunk_bounds(ci, cj, margin=False)
    px, py = rng.uniform(x0, x1, 500), rng.uniform(y0, y1, 500)
    r = np.floor((chicago.y1 - py) / chicago.res).astype(np.int64) - ci * n + m
    c = np.floor((px - chicago.x0) / chicago.res).astype(np.int64) - cj * n + m
    want = (lay.cls[r, c], lay.height[r, c], lay.mat[r, c], lay.obj[r, c])
    for a, b in zip(chicago.sample_layers(px, py), want, strict=True):
        assert np.array_equal(a, b)


def test_local_layers_read_in_place_equal_the_copied_window(chicago):
    """:class:`LocalLayers` gathers points from the chunks without copying the window; the
    result equals a look-up in the assembled window (which equals the chunks' pixels)."""
    xy = np.array([9.0 * 960 - 10.0, 15360 - 14.0 * 960 + 25.0])  # a corner of four chunks
    loc = chicago.local_layers(xy, 300.0)
    assert len(loc.parts) == 4
    rng = np.random.default_rng(1)
    px, py = xy[0] + rng.uniform(-320, 320, 3000), xy[1] + rng.uniform(-320, 320, 3000)
    r, c = loc.index(px, py)
    assert np.array_equal(loc.packed_at(px, py), loc.packed[r, c])
    gr, gc = r + loc.gr0, c + loc.gc0
    n = chicago.chunk_px
    direct = np.array(
        [chicago.chunk_packed(a // n, b // n)[a % n, b % n] for a, b in zip(gr, gc, strict=True)]
    )
    assert np.array_equal(loc.packed_at(px, py), direct)


def _feature_points(w) -> dict[str, tuple[float, float]]:
    f = w.features
    (a, b), (d0, d1) = f.rails[0], f.diagonals[0]
    pts = f.river[2][0]
    y = 0.5 * (w.grid.bounds[1] + w.grid.bounds[3])
    return {
        "rail": tuple(a + 0.4 * (b - a)),
        "diagonal": tuple(d0 + 0.05 * (d1 - d0)),
        "river": tuple(pts[len(pts) // 2]),
        "lake": (float(f.shore_x(np.array(y))) - 100.0, y),
    }


@pytest.mark.parametrize("feature", ["rail", "diagonal", "river", "lake"])
def test_surface_classes_on_a_lattice_equal_the_whole_array_evaluation(chicago, feature):
    """On a pixel lattice the rails, diagonals, river and lake are computed only near them;
    every class equals the evaluation over all points (the arrays broadcast to full size)."""
    cx, cy = _feature_points(chicago)[feature]
    x, y = _lattice(chicago, cx, cy, 200)
    fast = surface_classes(chicago.plan, chicago.features, x, y, chicago.res)
    X, Y = np.broadcast_arrays(x, y)
    full = surface_classes(chicago.plan, chicago.features, X, Y, chicago.res)
    assert np.array_equal(fast, full)
    want = {"rail": V.TRACK, "diagonal": V.MARK_Y, "river": V.WATER, "lake": V.BEACH}[feature]
    assert (fast == want).sum() > 50  # the feature is really in the window


def test_segment_windows_hold_every_point_within_reach():
    """Random segments (any direction, axis-parallel ones too) over a lattice: every point
    closer than the reach lies in exactly one window (strips do not overlap)."""
    rng = np.random.default_rng(2)
    x = (np.arange(300) * 0.7 + 3.0)[None, :]
    y = (250.0 - np.arange(280) * 0.7)[:, None]
    segs = [rng.uniform(-50, 260, (2, 2)) for _ in range(20)]
    segs += [np.array([[10.0, 100.0], [200.0, 100.0]]), np.array([[80.0, -40.0], [80.0, 300.0]])]
    for a, b in segs:
        dist, _ = _seg_dist(x, y, a, b)
        count = np.zeros(dist.shape, int)
        for ix, xp, yp in _seg_windows(x, y, a, b, 13.0, True):
            count[ix] += 1
            assert np.array_equal(_seg_dist(xp, yp, a, b)[0], dist[ix])
        assert (count[dist < 13.0] == 1).all() and count.max() <= 1


def _shadow_brute(height, res, cap, max_px, n_steps, crop):
    """Per pixel and per step: is the surface ``k`` px towards the sun higher than the sun ray
    (flat ground beyond the window)?"""
    H, W = height.shape
    r0, c0, h, w = crop
    out = np.zeros((h, w), bool)
    hmax = float(height.max())
    tan_el = math.tan(math.radians(cap.sun_el_deg))
    k_max = min(hmax / tan_el / res, float(max_px))
    if hmax <= 0.5 or k_max < 1:
        return out
    de, dn = cap.sun_dir
    steps = [
        (int(round(-k * dn)), int(round(k * de)))
        for k in np.unique(np.rint(np.geomspace(1.0, k_max, n_steps)))
    ]
    for i in range(h):
        for j in range(w):
            r, c = r0 + i, c0 + j
            for dr, dc in steps:
                if dr == 0 and dc == 0:
                    continue
                rr, cc = r + dr, c + dc
                src = height[rr, cc] if 0 <= rr < H and 0 <= cc < W else np.float32(0.0)
                thr = math.hypot(dr, dc) * res * tan_el + 0.3
                if src > height[r, c] + np.float32(thr):
                    out[i, j] = True
                    break
    return out


def test_shadow_mask_of_a_crop_matches_brute_force(chicago):
    rng = np.random.default_rng(3)
    height = np.zeros((40, 52), np.float32)
    for _ in range(12):
        r, c = rng.integers(0, 36), rng.integers(0, 48)
        height[r : r + 4, c : c + 5] = rng.uniform(2, 30)
    height[:2, :] = height[:, -2:] = -5.0  # below ground at the edges: the window's border test
    seen = 0
    for k, crop in enumerate([(0, 0, 40, 52), (6, 9, 20, 30), (30, 40, 10, 12)]):
        cap = chicago.capture(k % 4)  # several sun directions
        want = _shadow_brute(height, 0.9375, cap, 24, 24, crop)
        got = shadow_mask(height, 0.9375, cap, max_px=24, crop=crop)
        assert np.array_equal(got, want), crop
        whole = shadow_mask(height, 0.9375, cap, max_px=24)
        r0, c0, h, w = crop
        assert np.array_equal(got, whole[r0 : r0 + h, c0 : c0 + w])
        seen += int(want.sum())
    assert seen > 100


def test_cars_are_painted_like_one_box_after_another(chicago):
    """The vectorised car painter against the loop it replaces (rounding half to even, at
    least one pixel, later cars over earlier ones, boxes cut at the window's edges)."""
    rng = np.random.default_rng(4)
    res, H, W = 0.9375, 60, 70
    bounds = (0.0, 0.0, W * res, H * res)
    cars = np.stack(
        [
            rng.uniform(-3, W * res + 3, 300),
            rng.uniform(-3, H * res + 3, 300),
            rng.integers(0, 2, 300).astype(float),
            rng.integers(0, 65535, 300).astype(float),
        ],
        1,
    )
    z = np.zeros((H, W))
    lay = Layers(z, z, z, z, bounds, res, cars)
    cap = chicago.capture("aerial")
    got = np.zeros((H, W, 3), np.float32)
    _draw_cars(got, lay, cap)
    want = np.zeros((H, W, 3), np.float32)
    for x, y, along_x, h in cars[cars_present(cars[:, 3], cap)]:
        hx, hy = (2.2, 0.95) if along_x else (0.95, 2.2)
        c0, c1 = int(round((x - hx) / res)), int(round((x + hx) / res))
        r0, r1 = int(round((H * res - y - hy) / res)), int(round((H * res - y + hy) / res))
        c0, c1, r0, r1 = max(c0, 0), min(max(c1, c0 + 1), W), max(r0, 0), min(max(r1, r0 + 1), H)
        if c1 > c0 and r1 > r0:
            want[r0:r1, c0:c1] = CAR_RGB[int(h) % len(CAR_RGB)]
    assert np.array_equal(got, want) and want.any()


def test_car_slots_near_a_point_and_in_a_window(chicago):
    """The slots in overlapping chunks, de-duplicated then filtered, as the plain computation
    does it; the sorted look-up in x only saves time."""
    xy = np.array([9.0 * 960 + 3.0, 15360 - 14.0 * 960 - 2.0])
    ci, cj = 14, 9
    everything = np.unique(
        np.concatenate([chicago.chunk(a, b).cars for a in (ci - 1, ci) for b in (cj - 1, cj)]),
        axis=0,
    )
    for cap in (chicago.capture(0), chicago.capture(1)):
        near = everything[
            (np.abs(everything[:, 0] - xy[0]) < 65.0) & (np.abs(everything[:, 1] - xy[1]) < 65.0)
        ]
        want = near[cars_present(near[:, 3], cap)]
        assert np.array_equal(chicago.cars_near(xy, 65.0, cap), want) and len(want)
    n = chicago.chunk_px
    lay = chicago.window_layers(ci * n - 40, cj * n - 50, 90, 100)
    b = lay.bounds
    keep = (
        (everything[:, 0] > b[0] - 5)
        & (everything[:, 0] < b[2] + 5)
        & (everything[:, 1] > b[1] - 5)
        & (everything[:, 1] < b[3] + 5)
    )
    assert np.array_equal(lay.cars, everything[keep]) and keep.any()


def test_block_cache_returns_what_the_generator_makes(chicago, monkeypatch):
    """Cached blocks equal freshly generated ones, and the cache stays bounded."""
    monkeypatch.setattr(plan_mod, "BLOCK_CACHE", 5)
    p = plan_mod.CityPlan(chicago.plan.c, chicago.grid, 7)
    anchors = p.blocks_in_uv(3000.0, 3000.0, 3900.0, 3900.0)
    first = [p.block_features(a) for a in anchors]
    assert len(p._block_cache) == 5
    for a, bf in zip(anchors, first, strict=True):
        fresh = p._make_block(a)
        again = p.block_features(a)
        for name in ("rects", "rect_cls", "rect_h", "rect_mat", "rect_hash", "trees", "cars"):
            assert np.array_equal(getattr(fresh, name), getattr(bf, name))
            assert np.array_equal(getattr(again, name), getattr(bf, name))


def test_block_accumulator_equals_row_by_row_arrays():
    """Single rows and arrays of rows, mixed, come out in the order they went in."""
    acc = plan_mod._Acc()
    rows = []
    rng = np.random.default_rng(5)
    for k in range(6):
        if k % 2:
            arr = rng.uniform(0, 10, (3, 8))
            arr[:, 2:4] = arr[:, 0:2] + rng.uniform(0.5, 3.0, (3, 2))
            acc.rects(arr)
            rows += [tuple(r) for r in arr]
        else:
            r = (1.0, 2.0, 4.0 + k, 5.0, 3, 7.5, 2, 999)
            acc.rect(*r)
            rows.append(r)
    acc.rect(0.0, 0.0, 0.1, 5.0, 1)  # too thin: dropped
    bf = acc.done()
    want = np.array(rows, dtype=np.float64)
    assert np.array_equal(bf.rects, want[:, :4])
    assert np.array_equal(bf.rect_h, want[:, 5].astype(np.float32))
    assert np.array_equal(bf.rect_hash, want[:, 7].astype(np.uint16))
    assert bf.trees.shape == (0, 4) and bf.cars.shape == (0, 4)


def test_packed_layers_round_trip_any_values():
    rng = np.random.default_rng(6)
    shape = (17, 23)
    cls = rng.integers(0, 256, shape).astype(np.uint8)
    mat = rng.integers(0, 256, shape).astype(np.uint8)
    obj = rng.integers(0, 65536, shape).astype(np.uint16)
    height = rng.normal(0, 100, shape).astype(np.float32)
    height[0, :3] = (-0.0, np.inf, 1e-42)
    pk = PackedLayers(Layers(cls, height, mat, obj, (0, 0, 1, 1), 1.0, np.zeros((0, 4))))
    back = pk.unpack()
    assert np.array_equal(back.cls, cls) and np.array_equal(back.mat, mat)
    assert np.array_equal(back.obj, obj)
    assert np.array_equal(back.height.view(np.uint32), height.view(np.uint32))


def test_unique_rows_is_numpy_unique_along_rows():
    rng = np.random.default_rng(7)
    for n in (0, 1, 2, 5, 200):
        rows = rng.integers(0, 3, (n, 4)).astype(np.float64) * 1.5 - 1.0  # many repeats
        rows[: n // 2, 3] += rng.random(n // 2)
        rows = np.concatenate([rows, rows[::3]])  # exact duplicates too
        want = np.unique(rows, axis=0)
        got = unique_rows(rows)
        assert got.shape == want.shape and np.array_equal(got, want), n
