"""wag.world: configuration, splits, street sampling, routes and odometry (no heavy rendering)."""

import math

import numpy as np
import pytest

from wag.config import ConfigError
from wag.geo import CHICAGO, SINGAPORE
from wag.world import GENERATOR_VERSION, Route, load_world, odometry
from wag.world.vocab import MARK_W, MARK_Y, ROAD

DRIVABLE = (ROAD, MARK_W, MARK_Y)


def test_interface_and_presets(chicago, singapore):
    assert chicago.grid == CHICAGO.grid and singapore.grid == SINGAPORE.grid
    assert chicago.frame == CHICAGO.frame
    assert chicago.version == GENERATOR_VERSION and chicago.name == chicago.preset == "chicago"
    assert chicago.config["difficulty"] == chicago.difficulty
    assert load_world("chicago", 3, difficulty=0.0).difficulty == 0.0
    w = load_world("singapore", 0, overrides={"capture": {"noise_std": 1.5}})
    assert w.config["capture"]["noise_std"] == 1.5


def test_config_is_strict():
    with pytest.raises(ConfigError, match="noise_sd"):
        load_world("chicago", 0, overrides={"capture": {"noise_sd": 1.0}})
    with pytest.raises(ConfigError, match="valid world presets"):
        load_world("paris", 0)
    with pytest.raises(ValueError, match="difficulty"):
        load_world("chicago", 0, difficulty=-1)


def test_difficulty_zero_makes_captures_identical():
    w = load_world("chicago", 0, difficulty=0.0)
    caps = [w.capture("aerial")] + [w.capture(k) for k in range(w.n_ground)]
    fields = [
        (
            c.sun_az_deg,
            c.sun_el_deg,
            c.gain,
            c.exposure,
            c.gamma,
            c.haze,
            c.noise_std,
            c.season,
            c.transient_density,
            c.change_frac,
            c.salt,
            c.noise_offset,
        )
        for c in caps
    ]
    assert all(f == fields[0] for f in fields)
    hard = load_world("chicago", 0, difficulty=1.0)
    assert hard.capture("aerial").sun_az_deg != hard.capture(0).sun_az_deg
    with pytest.raises(ValueError, match="n_ground"):
        hard.capture(hard.n_ground)


@pytest.mark.parametrize("preset", ["chicago", "singapore"])
def test_split_regions_disjoint_and_cover(preset, chicago, singapore):
    w = chicago if preset == "chicago" else singapore
    regions = w.split_regions
    boxes = [(name, b) for name, bs in regions.items() for b in bs]
    for k, (n1, a) in enumerate(boxes):  # pairwise disjoint (open interiors)
        for n2, b in boxes[k + 1 :]:
            overlap = (
                min(a[2], b[2]) - max(a[0], b[0]) > 1e-9
                and min(a[3], b[3]) - max(a[1], b[1]) > 1e-9
            )
            assert not overlap, (n1, a, n2, b)
    idx = {s: set(w.tile_indices_of_split(s).tolist()) for s in ("train", "val", "test")}
    assert (
        not (idx["train"] & idx["test"])
        and not (idx["train"] & idx["val"])
        and not (idx["val"] & idx["test"])
    )
    # brute force: a tile is in a split iff its centre is inside one of the split's boxes
    centres = w.grid.all_centers_xy()
    for s, bs in regions.items():
        inside = np.zeros(len(centres), bool)
        for a, b, c, d in bs:
            inside |= (
                (centres[:, 0] > a)
                & (centres[:, 0] < c)
                & (centres[:, 1] > b)
                & (centres[:, 1] < d)
            )
        assert set(np.flatnonzero(inside).tolist()) == idx[s]
    # the guard band keeps train tiles away from test tiles (Chebyshev distance in tiles)
    g = w.config["splits"]["guard_tiles"]
    ti = np.array(sorted(idx["test"]))
    tr = np.array(sorted(idx["train"]))
    it, jt = np.divmod(ti, w.grid.cols)
    ir, jr = np.divmod(tr, w.grid.cols)
    dmin = np.min(np.maximum(np.abs(ir[:, None] - it[None]), np.abs(jr[:, None] - jt[None])))
    assert dmin > g
    assert len(idx["train"]) + len(idx["val"]) + len(idx["test"]) > 0.6 * w.grid.n_tiles
    if preset == "chicago":
        assert len(idx["test"]) >= 1024
        assert np.array_equal(w.test_tile_indices(), np.array(sorted(idx["test"])))


def test_sample_street_xy_on_carriageway_and_in_split(chicago, singapore):
    for w, split in ((chicago, "test"), (singapore, "train"), (chicago, None)):
        rng = np.random.default_rng(5)
        xy = w.sample_street_xy(300, rng, split)
        assert xy.shape == (300, 2)
        assert np.all(np.isin(w.surface_class_at(xy), DRIVABLE))
        assert np.all(w.grid.contains(xy))
        if split is not None:
            inside = np.zeros(len(xy), bool)
            for a, b, c, d in w.split_regions[split]:
                inside |= (xy[:, 0] >= a) & (xy[:, 0] < c) & (xy[:, 1] > b) & (xy[:, 1] <= d)
            assert inside.all()
    again = chicago.sample_street_xy(300, np.random.default_rng(5), None)
    assert np.array_equal(again, xy)
    with pytest.raises(ValueError, match="unknown split"):
        chicago.sample_street_xy(3, np.random.default_rng(0), "dev")


def test_odometry_noise_matches_specification():
    rng = np.random.default_rng(0)
    T = 40001
    steps = rng.uniform(50, 400, T - 1)[:, None] * np.stack(
        [np.cos(a := rng.uniform(0, 2 * np.pi, T - 1)), np.sin(a)], 1
    )
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(steps, axis=0)])
    for frac in (0.02, 0.05):
        od = odometry(xy, frac, np.random.default_rng(1))
        true = np.diff(xy, axis=0)
        z = (od - true) / (frac * np.linalg.norm(true, axis=1, keepdims=True))  # should be N(0, 1)
        n = z.size
        assert abs(z.mean()) < 4.0 / math.sqrt(n)
        assert abs(z.std() - 1.0) < 4.0 * math.sqrt(0.5 / n)
        assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 4.0 / math.sqrt(len(z))
    assert np.array_equal(odometry(xy, 0.0, rng), np.diff(xy, axis=0))
    with pytest.raises(ValueError, match="route_xy"):
        odometry(np.zeros((1, 2)), 0.02, rng)


def _check_route(w, r: Route, length: float, steps: int) -> None:
    assert r.xy.shape == (steps + 1, 2) and r.steps == steps
    assert r.spacing_m == pytest.approx(length / steps)
    assert r.length_m == pytest.approx(length)
    x0, y0, x1, y1 = w.grid.bounds
    assert np.all(
        (r.path_xy[:, 0] > x0)
        & (r.path_xy[:, 0] < x1)
        & (r.path_xy[:, 1] > y0)
        & (r.path_xy[:, 1] < y1)
    )
    # every position and every driven point is on a carriageway
    assert np.all(np.isin(w.surface_class_at(r.xy), DRIVABLE))
    assert np.all(np.isin(w.surface_class_at(r.path_xy), DRIVABLE))
    # positions are spacing_m apart along the path (arc length found by brute force) and the
    # straight chords between them are never longer
    chord = np.linalg.norm(np.diff(r.xy, axis=0), axis=1)
    assert np.all(chord <= r.spacing_m + 1e-6)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(r.path_xy, axis=0), axis=1))])
    arc = []
    for q in r.xy:
        for k in range(len(r.path_xy) - 1):
            a, b = r.path_xy[k], r.path_xy[k + 1]
            L = np.linalg.norm(b - a)
            t = np.clip(np.dot(q - a, b - a) / max(L * L, 1e-12), 0.0, 1.0)
            if np.linalg.norm(a + t * (b - a) - q) < 1e-6 and (
                not arc or cum[k] + t * L >= arc[-1] - 1e-6
            ):
                arc.append(cum[k] + t * L)
                break
    assert len(arc) == len(r.xy)
    assert np.allclose(np.diff(arc), r.spacing_m, atol=1e-6)
    # the driven path's total length (brute-force sum) reaches the route length
    seg = np.linalg.norm(np.diff(r.path_xy, axis=0), axis=1)
    assert seg.sum() == pytest.approx(r.length_m, abs=r.spacing_m)


def test_chicago_route_follows_the_street_grid(chicago):
    r = chicago.route("C-2")
    _check_route(chicago, r, 36000.0, 104)
    p = chicago.plan
    # the drive runs along street centre lines: x on a N-S street or y on an E-W street
    on_ns = np.abs(r.path_xy[:, 0] / p.su - np.rint(r.path_xy[:, 0] / p.su)) < 1e-6
    on_ew = np.abs(r.path_xy[:, 1] / p.sv - np.rint(r.path_xy[:, 1] / p.sv)) < 1e-6
    assert np.all(on_ns | on_ew)
    assert on_ns.mean() > 0.1 and on_ew.mean() > 0.1  # it turns
    assert np.array_equal(chicago.route("C-2").xy, r.xy)
    assert not np.array_equal(chicago.route("C-3").xy[:5], r.xy[:5])
    with pytest.raises(ValueError, match="valid"):
        chicago.route("C-9")


def test_singapore_route(singapore):
    r = singapore.route("singapore")
    _check_route(singapore, r, 5000.0, 100)
    assert r.spacing_m == pytest.approx(50.0)
    assert singapore.config["routes"]["noise_frac"] == 0.05
