"""Street cameras (wag.world.camera): pinhole ray angles from the intrinsics, perspective views
against a per-pixel brute-force ray cast, the 360-degree camera bit for bit today's panorama,
headings and mounting yaw, the panorama-to-pinhole reprojection, and clear errors."""

import hashlib
import math

import numpy as np
import pytest

from wag.world import Camera, load_world, pinhole_from_panorama, render_view
from wag.world import vocab as V
from wag.world.panorama import _angle_tables, _render, cast, pano_angles, view_rays

#: sha256 of panoramas rendered by the renderer BEFORE it learnt pinhole views (commit 9091c62):
#: (preset, difficulty, xy, size, capture, sha256)
PANORAMA_SHA256 = [
    ("chicago", 0.0, (10500.7, 14550.9), (32, 128), 0, "6fe41c3f3338e38af3e86c9bfb46703d04c803242677e63f3c92d4e2f0780c43"),  # noqa: E501
    ("chicago", 1.0, (10500.7, 14550.9), (32, 128), 3, "5afccf13e20c57c0aef5aabceefd751531bcce3d178eec811be1d51cfaf046bc"),  # noqa: E501
    ("chicago", 1.0, (10480.0, 14551.0), (64, 256), "ground@17", "195181137c0ef482a8552e14dcede612c0680736a5cbcc5fca82bfc595781817"),  # noqa: E501
    ("singapore", 1.0, (815.5, 97.4), (32, 128), 1, "3e6697d643fbd6f8b008110ed689ef687294818e33e69bd683c4413560e287b9"),  # noqa: E501
    ("singapore", 1.0, (907.4, 107.1), (16, 64), 2, "fe269532ff4f511df875299826b82a7bee925559341c656cdb05f707ea070071"),  # noqa: E501
    ("singapore", 1.0, (752.2, 243.5), (32, 128), "ground@5", "57c0af2ac2ec46d06e4177bf51ac04fcce30c1894d9824e5db3bd7cb23fdc133"),  # noqa: E501
]  # fmt: skip


def _rays_from_intrinsics(camera: Camera, heading_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Independent ray angles: ``K^-1 (c + 0.5, r + 0.5, 1)`` (x right, y down, z forward),
    turned to the heading in east/north/up, then ``atan2`` of the 3-D direction."""
    H, W = camera.size
    f = (W / 2) / math.tan(math.radians(camera.fov_deg) / 2)
    K = np.array([[f, 0.0, W / 2], [0.0, f, H / 2], [0.0, 0.0, 1.0]])
    rr, cc = np.meshgrid(np.arange(H) + 0.5, np.arange(W) + 0.5, indexing="ij")
    ray = np.linalg.solve(K, np.stack([cc.ravel(), rr.ravel(), np.ones(H * W)]))  # (3, HW)
    t = math.radians(heading_deg + camera.mount_yaw_deg)
    fwd, right, up = (
        np.array([math.sin(t), math.cos(t), 0]),
        np.array([math.cos(t), -math.sin(t), 0]),
        np.array([0, 0, 1.0]),
    )  # noqa: E501
    d = fwd[:, None] * ray[2] + right[:, None] * ray[0] - up[:, None] * ray[1]  # (3, HW) e, n, u
    az = np.mod(np.arctan2(d[0], d[1]), 2 * math.pi).reshape(H, W)
    el = np.arctan2(d[2], np.hypot(d[0], d[1])).reshape(H, W)
    return az, el


@pytest.mark.parametrize(
    "name,size,heading,yaw",
    [("fov90", (32, 32), 0.0, 0.0), ("fov72", (8, 12), 37.5, -20.0), ("fov60", (5, 7), 300, 90)],
)
def test_pinhole_angles_are_the_inverse_intrinsics_turned_to_the_heading(name, size, heading, yaw):
    cam = Camera("pinhole", Camera.from_name(name).fov_deg, size, yaw)
    az, el = cam.angles(heading)
    want_az, want_el = _rays_from_intrinsics(cam, heading)
    assert az.shape == (size[1],) and el.shape == size
    d_az = np.angle(np.exp(1j * (want_az - az[None, :])))  # every row: the column's azimuth
    assert np.abs(d_az).max() < 1e-12 and np.abs(el - want_el).max() < 1e-12
    assert (az >= 0).all() and (az < 2 * math.pi).all()
    # the horizontal field of view spans the outer pixel edges: fov - one pixel between centres
    span = math.degrees(np.angle(np.exp(1j * (az[-1] - az[0]))))
    f = cam.focal_px
    assert span == pytest.approx(2 * math.degrees(math.atan((size[1] / 2 - 0.5) / f)), abs=1e-9)
    pano = Camera.from_name("pano", (8, 16))
    a, e = pano.angles(123.0)  # north-aligned: the heading is ignored
    want_a, want_e = pano_angles((8, 16), 45.0)
    assert np.array_equal(a, want_a) and np.array_equal(
        e, np.broadcast_to(want_e[:, None], (8, 16))
    )


def _march(cls, hei, d, el, cam=2.5, crown_base=0.45):
    """First sample a ray of elevation ``el`` meets along one column's samples (K: sky), and the
    class it sees: a crown (TREE, rising rays only), the grass under one, or the solid surface."""
    for k in range(len(d)):
        z = cam + d[k] * math.tan(el)
        tree = cls[k] == V.TREE
        if tree and el > 0 and crown_base * hei[k] <= z <= hei[k]:
            return k, V.TREE
        if z <= (0.0 if tree else hei[k]):
            return k, (V.GRASS if tree else int(cls[k]))
    return len(d), None


def _check_against_brute_force(rays, az, el, sample=None):
    """Each pixel's own ray marched over the height field (sampled by ``sample(az)`` or, if
    None, the renderer's samples of its column) gives the renderer's hit and class."""
    H, W = el.shape
    K = len(rays.d)
    for c in range(W):
        cls, hei = (rays.cls[c], rays.hei[c]) if sample is None else sample(az[0, c])
        for r in range(H):
            k, hc = _march(cls, hei, rays.d, el[r, c])
            assert rays.k_hit[c, r] == k, (r, c)
            if k < K:
                assert rays.hit_cls[c, r] == hc, (r, c)
    return rays


@pytest.fixture(scope="module")
def plain_singapore():
    """Singapore with identical captures and no parked cars: its rays see the plain layers."""
    return load_world("singapore", 0, difficulty=0.0, overrides={"capture": {"car_density": 0.0}})


@pytest.mark.parametrize("xy,heading", [((1311.6, 1148.4), 0.0), ((564.0, 461.1), 120.0)])
def test_pinhole_view_matches_a_per_pixel_brute_force_ray_cast(plain_singapore, xy, heading):
    w = plain_singapore
    cam = Camera.from_name("fov90", (8, 12))
    az, el = _rays_from_intrinsics(cam, heading)
    rng_m = float(w.config["render"]["pano_range_m"])
    loc = w.local_layers(xy, rng_m + 4.0)
    d = np.geomspace(0.6, rng_m, int(w.config["render"]["pano_samples"]))

    def sample(a):  # the world's layers along the pixel's own ray
        cls, hei, _, _ = loc.at(xy[0] + math.sin(a) * d, xy[1] + math.cos(a) * d)
        return cls, hei

    rays = view_rays(w, xy, heading, cam, 0)
    _check_against_brute_force(rays, az, el, sample)
    seen = rays.hit_cls[rays.k_hit < len(d)]
    assert (rays.is_tree.sum() >= 3) and (seen == V.BUILDING).sum() >= 3  # crowns and facades
    assert (rays.k_hit == len(d)).sum() >= 3  # and sky


def test_pinhole_view_casts_through_cars_and_changed_buildings(singapore):
    """With the capture's cars and changes: every pixel marched over its column's samples."""
    cam = Camera("pinhole", 75.0, (10, 7), mount_yaw_deg=-30.0)
    for xy, heading, capture in (((1311.6, 1148.4), 30.0, 2), ((815.5, 97.4), 200.0, "ground@3")):
        az, el = _rays_from_intrinsics(cam, heading)
        rays = view_rays(singapore, xy, heading, cam, capture)
        _check_against_brute_force(rays, az, el)
        img = singapore.render_view(xy, heading, cam, capture)
        assert img.shape == (10, 7, 3) and img.dtype == np.uint8


def test_centre_column_is_the_panorama_column_at_that_azimuth(singapore):
    """An odd-width pinhole's centre column looks exactly along the heading: at heading 90 it
    samples the same points as the 128-wide panorama's column 32 (east), so it meets what the
    caster finds in that column at its own elevations."""
    xy = (564.0, 461.1)
    cam = Camera.from_name("fov72", (9, 15))
    view = view_rays(singapore, xy, 90.0, cam, 1)
    pano = view_rays(singapore, xy, 0.0, Camera.from_name("pano"), 1)
    for name in ("cls", "hei", "mat", "obj"):
        assert np.array_equal(getattr(view, name)[7], getattr(pano, name)[32]), name
    k, t = cast(pano.hei[32:33], pano.cls[32:33] == V.TREE, pano.d, view.el[7], 2.5)
    assert np.array_equal(k[0], view.k_hit[7]) and np.array_equal(t[0], view.is_tree[7])


@pytest.mark.parametrize("case", PANORAMA_SHA256, ids=lambda c: f"{c[0]}-{c[4]}")
def test_the_360_camera_is_todays_panorama_bit_for_bit(case):
    preset, difficulty, xy, size, capture, sha = case
    w = load_world(preset, 0, difficulty=difficulty)
    pano = w.render_panorama(xy, size, capture)
    assert hashlib.sha256(pano.tobytes()).hexdigest() == sha
    for heading in (0.0, 77.0):
        assert np.array_equal(
            w.render_view(xy, heading, Camera.from_name("pano", size), capture), pano
        )
    # the per-ray path (one elevation per pixel, as a pinhole uses) renders the same bits
    H, W = size
    _, el, sa, ca, tan_el = _angle_tables(H, W, 45.0)
    el2, tan2 = (np.ascontiguousarray(np.broadcast_to(a, (W, H))) for a in (el, tan_el))
    assert np.array_equal(_render(w, xy, capture, sa, ca, el2, tan2), pano)


def test_cast_per_ray_elevations_equal_shared_rows():
    rng = np.random.default_rng(3)
    W, K, H = 16, 40, 20
    d = np.geomspace(0.6, 200.0, K)
    height = np.where(rng.random((W, K)) < 0.15, rng.uniform(0, 40, (W, K)), 0.0).astype(np.float32)
    tree = (height > 0) & (rng.random((W, K)) < 0.4)
    _, el = pano_angles((H, W), 45.0)
    a = cast(height, tree, d, el, 2.5)
    b = cast(height, tree, d, np.broadcast_to(el, (W, H)), 2.5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    el2 = rng.uniform(-0.7, 0.7, (W, H))  # and per-ray elevations against the brute-force march
    k_hit, is_tree = cast(height, tree, d, el2, 2.5)
    cls = np.where(tree, V.TREE, V.BUILDING)
    for w in range(W):
        for r in range(H):
            k, hc = _march(cls[w], height[w], d, el2[w, r])
            assert (k_hit[w, r], is_tree[w, r]) == (k, hc == V.TREE), (w, r)


def test_heading_and_mounting_yaw_turn_the_view_alike(singapore):
    xy = (1311.6, 1148.4)
    for h in (10.0, 300.0):
        ahead = singapore.render_view(xy, h + 90.0, Camera("pinhole", 72.0, (8, 10)), 1)
        side = singapore.render_view(xy, h, Camera("pinhole", 72.0, (8, 10), mount_yaw_deg=90.0), 1)
        assert np.array_equal(ahead, side)
        assert not np.array_equal(
            ahead, singapore.render_view(xy, h, Camera("pinhole", 72.0, (8, 10)), 1)
        )  # noqa: E501


def _bilinear_loop(pano, az, el, E=45.0):
    """Per pixel: the panorama's continuous (row, column) of the ray, four neighbours."""
    H, W = pano.shape[:2]
    h, w = el.shape
    out = np.zeros((h, w, 3))
    for r in range(h):
        for c in range(w):
            x = az[r, c] / (2 * math.pi) * W
            y = min(max((1 - el[r, c] / math.radians(E)) * H / 2 - 0.5, 0.0), H - 1.0)
            x0, y0 = math.floor(x), min(math.floor(y), H - 2)
            fx, fy = x - x0, y - y0
            p = [[pano[y0 + i, (x0 + j) % W].astype(float) for j in (0, 1)] for i in (0, 1)]
            out[r, c] = (1 - fy) * ((1 - fx) * p[0][0] + fx * p[0][1]) + fy * (
                (1 - fx) * p[1][0] + fx * p[1][1]
            )
    return out


def test_pinhole_from_panorama_is_bilinear_reprojection_batched():
    rng = np.random.default_rng(0)
    panos = rng.integers(0, 256, (3, 8, 24, 3)).astype(np.uint8)
    cams = [
        Camera("pinhole", 60.0, (5, 6)),
        Camera("pinhole", 100.0, (5, 6), 15.0),
        Camera.from_name("fov60-100", (5, 6)).sample(rng),
    ]  # noqa: E501
    heads = np.array([0.0, 181.0, 359.5])  # 359.5: the rays wrap past column 0
    got = pinhole_from_panorama(panos.astype(np.float32), heads, cams)
    assert got.shape == (3, 5, 6, 3) and got.dtype == np.float32
    for b in range(3):
        want = _bilinear_loop(panos[b], *_rays_from_intrinsics(cams[b], heads[b]))
        assert np.abs(got[b] - want).max() < 1e-3
        one = pinhole_from_panorama(panos[b], heads[b], cams[b])  # unbatched, uint8: rounded
        assert one.dtype == np.uint8 and np.abs(one - np.rint(want)).max() <= 1


def test_pinhole_from_panorama_approximates_the_rendered_view(singapore):
    """Reprojected from a 64 x 256 panorama, a 32 x 32 fov90 view is close to the rendered one
    at the same pose, and far from the view 90 degrees away (numbers in the issue report)."""
    cam = Camera.from_name("fov90")
    same, other = [], []
    for xy, h in (((1311.6, 1148.4), 0.0), ((564.0, 461.1), 120.0), ((815.5, 97.4), 250.0)):
        pano = singapore.render_panorama(xy, (64, 256), 0)
        rep = pinhole_from_panorama(pano, h, cam).astype(float)
        same.append(np.abs(rep - singapore.render_view(xy, h, cam, 0)).mean())
        other.append(np.abs(rep - singapore.render_view(xy, h + 90.0, cam, 0)).mean())
    assert np.mean(same) < 12.0 and np.mean(same) < 0.5 * np.mean(other), (same, other)


def test_camera_names_and_sampling():
    for name in ("pano", "fov90", "fov72", "fov72.5", "fov60-100"):
        assert Camera.from_name(name).name == name
    assert Camera.from_name("pano").size == (32, 128) and Camera.from_name("fov90").size == (32, 32)
    assert Camera.from_name("fov90", (16, 24)).size == (16, 24)
    cam = Camera.from_name("fov60-100")
    assert cam.fov_range == (60.0, 100.0) and cam.kind == "pinhole"
    fovs = np.array([cam.sample(np.random.default_rng(k)).fov_deg for k in range(2000)])
    assert fovs.min() >= 60 and fovs.max() < 100
    # U(60, 100): mean 80, sd 40 / sqrt(12) = 11.55; the mean of 2000 within 4 standard errors
    assert abs(fovs.mean() - 80.0) < 4 * 11.55 / math.sqrt(2000)
    assert abs(fovs.std() - 40 / math.sqrt(12)) < 0.5
    drawn = cam.sample(np.random.default_rng(1))
    assert drawn.fov_range is None and drawn == cam.sample(np.random.default_rng(1))
    fixed = Camera.from_name("fov90")
    assert fixed.sample(np.random.default_rng(0)) is fixed
    assert fixed.focal_px == pytest.approx(16.0)


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: Camera.from_name("fov0"), "fov_deg must be in"),
        (lambda: Camera.from_name("fov180"), "fov_deg must be in"),
        (lambda: Camera.from_name("fisheye"), "unknown camera 'fisheye'"),
        (lambda: Camera.from_name("fov100-60"), "lo < hi"),
        (lambda: Camera.from_name(90), "camera name must be a string"),
        (lambda: Camera("pinhole", 90.0, (1, 32)), "pinhole size"),
        (lambda: Camera("pinhole", 90.0, (32,)), "pair of ints"),
        (lambda: Camera("pinhole", 90.0, (32.5, 32)), "pair of ints"),
        (lambda: Camera("panorama", 360.0, (31, 128)), "even H"),
        (lambda: Camera("panorama", 360.0, (32, 128), 90.0), "north-aligned"),
        (lambda: Camera("panorama", 90.0, (32, 128)), "north-aligned"),
        (lambda: Camera("fisheye", 90.0, (32, 32)), "kind must be"),
        (lambda: Camera("pinhole", 90.0, (32, 32), float("nan")), "mount_yaw_deg"),
        (lambda: Camera.from_name("fov60-100").angles(0.0), r"sample\(rng\)"),
        (lambda: Camera.from_name("fov90").angles(float("inf")), "heading_deg"),
        (lambda: Camera.from_name("pano").focal_px, "pinhole camera only"),
    ],
)
def test_bad_cameras_raise_clear_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_views_and_reprojections_raise_clear_errors(singapore):
    cam = Camera.from_name("fov90", (4, 4))
    with pytest.raises(ValueError, match="ground captures"):
        render_view(singapore, (800.0, 100.0), 0.0, cam, "aerial")
    with pytest.raises(ValueError, match=r"sample\(rng\)"):
        render_view(singapore, (800.0, 100.0), 0.0, Camera.from_name("fov60-100"), 0)
    pano = np.zeros((2, 8, 16, 3), np.uint8)
    with pytest.raises(ValueError, match="pano must be"):
        pinhole_from_panorama(pano[0, :, :, 0], 0.0, cam)
    with pytest.raises(ValueError, match="heading_deg must be"):
        pinhole_from_panorama(pano, np.zeros(3), cam)
    with pytest.raises(ValueError, match="one image size"):
        pinhole_from_panorama(pano, np.zeros(2), [cam, Camera.from_name("fov90", (4, 6))])
    with pytest.raises(ValueError, match="one pinhole Camera or 2"):
        pinhole_from_panorama(pano, np.zeros(2), [cam, Camera.from_name("pano")])
    with pytest.raises(ValueError, match="elevation_deg"):
        pinhole_from_panorama(pano, 0.0, cam, elevation_deg=0.0)
