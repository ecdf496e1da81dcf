"""Route headings and body-frame odometry (wag.world.routes): headings along the driven polyline
(a brute-force walk along it), body odometry integrated back to the route (closed forms), and its
noise statistics against the normal distributions it draws from."""

import math

import numpy as np
import pytest

from wag.world import Route, body_odometry, load_world
from wag.world.routes import polyline_heading_deg


def _integrate(xy0, th0, odo):
    """The filter's motion without noise: translate in the old heading's frame, then turn."""
    xy, th = [np.asarray(xy0, float)], [float(th0)]
    for f, side, dy in odo:
        t = math.radians(th[-1])
        fwd, left = np.array([math.sin(t), math.cos(t)]), np.array([-math.cos(t), math.sin(t)])
        xy.append(xy[-1] + f * fwd + side * left)
        th.append(th[-1] + dy)
    return np.array(xy), np.array(th)


def _walk_headings(path, xy):
    """Brute force: walk the polyline forwards; each position lies on the first segment at or
    after the previous one that holds it (its start included, its end not, but at the very end)."""
    out, j = [], 0
    for t, p in enumerate(xy):
        while True:
            a, b = path[j], path[j + 1]
            ab = b - a
            u = float(np.dot(p - a, ab) / np.dot(ab, ab))
            on = np.linalg.norm(a + u * ab - p) < 1e-6 and -1e-9 <= u <= 1 + 1e-9
            last = t == len(xy) - 1
            if on and (u < 1 - 1e-9 or last or j == len(path) - 2):
                break
            j += 1
        out.append(math.degrees(math.atan2(ab[0], ab[1])) % 360.0)
    return np.array(out)


@pytest.fixture(scope="module")
def routes():
    w = load_world("singapore", 0)
    return [w.drive((700.0, 700.0), 2000.0, 10.0, np.random.default_rng(k)) for k in range(3)]


def test_headings_point_along_the_driven_path(routes):
    for r in routes:
        assert r.heading_deg.shape == (len(r.xy),) and r.heading_deg.dtype == np.float64
        assert (r.heading_deg >= 0).all() and (r.heading_deg < 360).all()
        assert np.abs(r.heading_deg - _walk_headings(r.path_xy, r.xy)).max() < 1e-9
        # and the step to the next position goes that way, but where the street bends
        d = np.diff(r.xy, axis=0)
        step = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
        off = np.abs((step - r.heading_deg[:-1] + 180.0) % 360.0 - 180.0)
        assert np.median(off) < 1.0 and (off < 5.0).mean() > 0.8


def test_a_route_without_headings_takes_its_steps_directions():
    xy = np.array([[0.0, 0.0], [0.0, 10.0], [0.0, 10.0], [10.0, 10.0], [10.0, 0.0]])
    r = Route("square", xy, 10.0, 30.0, xy.copy())
    assert np.allclose(r.heading_deg, [0.0, 90.0, 90.0, 180.0, 180.0])  # a stop: the next move
    assert np.allclose(polyline_heading_deg(xy, [0.0, 5.0, 10.0, 25.0, 30.0]), [0, 0, 90, 180, 180])
    with pytest.raises(ValueError, match="heading_deg must be"):
        Route("bad", xy, 10.0, 30.0, xy, heading_deg=np.zeros(3))


def test_noiseless_body_odometry_integrates_back_to_the_route(routes):
    for r in routes:
        odo = body_odometry(r.xy, r.heading_deg, 0.0, 0.0, np.random.default_rng(0))
        assert odo.shape == (len(r.xy) - 1, 3)
        assert (odo[:, 2] > -180).all() and (odo[:, 2] <= 180).all()
        xy, th = _integrate(r.xy[0], r.heading_deg[0], odo)
        assert np.abs(xy - r.xy).max() < 1e-8
        assert np.abs((th - r.heading_deg + 180.0) % 360.0 - 180.0).max() < 1e-9
        # mostly straight ahead: the spacing forward, little sideways
        assert np.median(odo[:, 0]) > 9.9 and np.median(np.abs(odo[:, 1])) < 0.1


def test_body_odometry_on_a_circle_is_its_closed_form():
    """Clockwise around a circle of radius R with tangent headings: each step of angle a is
    R sin a forward and R (1 - cos a) to the right (left = -R (1 - cos a)), and turns by a."""
    R, a = 50.0, math.radians(7.0)
    phi = np.arange(60) * a  # position angle clockwise from north, seen from the centre
    xy = R * np.stack([np.sin(phi), np.cos(phi)], 1)
    heading = np.degrees(phi) + 90.0  # the clockwise tangent
    odo = body_odometry(xy, heading, 0.0, 0.0, np.random.default_rng(0))
    assert np.allclose(odo[:, 0], R * math.sin(a), atol=1e-9)
    assert np.allclose(odo[:, 1], -R * (1 - math.cos(a)), atol=1e-9)
    assert np.allclose(odo[:, 2], 7.0, atol=1e-9)
    # heading wrap: 359 -> 1 is +2 degrees, 1 -> 359 is -2, a half turn is +180
    w = body_odometry(
        np.zeros((4, 2)), [359.0, 1.0, 359.0, 179.0], 0.0, 0.0, np.random.default_rng(0)
    )
    assert np.allclose(w[:, 2], [2.0, -2.0, 180.0]) and np.all(w[:, :2] == 0)


def test_body_odometry_noise_has_its_stated_distribution():
    rng = np.random.default_rng(7)
    n = 20000
    L = rng.uniform(2.0, 20.0, n)
    th = rng.uniform(0.0, 360.0, n + 1)
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(L[:, None] * rng.normal(size=(n, 2)) / 1.5, 0)])
    d = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    true = body_odometry(xy, th, 0.0, 0.0, rng)
    noisy = body_odometry(xy, th, 0.05, 2.0, np.random.default_rng(3))
    z = np.stack(
        [
            (noisy[:, 0] - true[:, 0]) / (0.05 * d),
            (noisy[:, 1] - true[:, 1]) / (0.05 * d),
            (noisy[:, 2] - true[:, 2]) / 2.0,
        ],
        1,
    )
    se = 1.0 / math.sqrt(n)
    for k in range(3):  # standard normal: mean, sd, P(|z| < 1) = 0.6827, P(|z| < 2) = 0.9545
        assert abs(z[:, k].mean()) < 4 * se and abs(z[:, k].std() - 1.0) < 4 * se / math.sqrt(2)
        for c, p in ((1.0, 0.682689), (2.0, 0.954500)):
            assert abs((np.abs(z[:, k]) < c).mean() - p) < 4 * math.sqrt(p * (1 - p) / n)
    assert np.abs(np.corrcoef(z.T) - np.eye(3)).max() < 4 * se  # independent
    again = body_odometry(xy, th, 0.05, 2.0, np.random.default_rng(3))
    assert np.array_equal(noisy, again)  # deterministic given the generator


@pytest.mark.parametrize(
    "args,match",
    [
        ((np.zeros((1, 2)), [0.0], 0.0, 0.0), "route_xy must have shape"),
        ((np.zeros((3, 3)), [0.0] * 3, 0.0, 0.0), "route_xy must have shape"),
        ((np.zeros((3, 2)), [0.0] * 2, 0.0, 0.0), "heading_deg must be"),
        ((np.zeros((3, 2)), [0.0, np.nan, 0.0], 0.0, 0.0), "heading_deg must be"),
        ((np.zeros((3, 2)), [0.0] * 3, -0.1, 0.0), "noise_frac and yaw_noise_deg"),
        ((np.zeros((3, 2)), [0.0] * 3, 0.0, float("nan")), "noise_frac and yaw_noise_deg"),
    ],
)
def test_body_odometry_bad_inputs(args, match):
    with pytest.raises(ValueError, match=match):
        body_odometry(*args, np.random.default_rng(0))
