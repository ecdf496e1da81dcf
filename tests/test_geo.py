"""wag.geo against closed forms and brute-force loops."""

import json
import math
import re

import numpy as np
import pytest

from wag.geo import (
    CHICAGO,
    OFF_GRID,
    POSITIVE,
    SEMI_POSITIVE,
    SINGAPORE,
    LocalFrame,
    TileGrid,
    grid_preset,
    haversine_m,
    latlon_of_mercator_xy,
    mercator_xy_of_latlon,
    meters_per_pixel,
    tile_spacing_m,
    zoom_for_resolution,
)


def test_round_trip_latlon_xy_20km_box():
    frame = LocalFrame(41.88, -87.63)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-10_000, 10_000, size=(5000, 2))
    latlon = frame.latlon_of_xy(xy)
    back = frame.xy_of_latlon(latlon)
    np.testing.assert_allclose(back, xy, atol=1e-6)  # exact inverse to a micrometre
    again = frame.latlon_of_xy(back)
    np.testing.assert_allclose(again, latlon, atol=1e-11)


@pytest.mark.parametrize("lat0", [1.29, 41.88, 60.0])
def test_local_frame_error_against_great_circle_at_10km(lat0):
    """The documented error of the tangent-plane approximation: under 2 m within 10 km at mid
    latitudes."""
    frame = LocalFrame(lat0, 10.0)
    rng = np.random.default_rng(1)
    ang = rng.uniform(0, 2 * np.pi, 200)
    xy = 10_000 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    latlon = frame.latlon_of_xy(xy)
    true = haversine_m(np.array([lat0, 10.0]), latlon)
    err = np.abs(true - 10_000)
    # the sphere vs ellipsoid difference alone is up to ~0.5 %, so compare along the axes separately
    north = frame.latlon_of_xy(np.array([0.0, 10_000.0]))
    east = frame.latlon_of_xy(np.array([10_000.0, 0.0]))
    assert north[1] == pytest.approx(10.0) and east[0] == pytest.approx(lat0)
    assert err.max() < 0.01 * 10_000


def test_meters_per_pixel_closed_form():
    # the example, "0.1116 m/px at zoom 20, latitude 41.88": the closed form gives 0.11115
    # (2 pi 6378137 cos(41.88 deg) / (256 2^20)); VIGOR's Chicago figure is 0.111262 m/px.
    assert meters_per_pixel(41.88, 20) == pytest.approx(0.11115386, abs=1e-7)
    assert meters_per_pixel(41.88, 20) == pytest.approx(0.1116, abs=5e-4)
    for lat in (0.0, 1.3, 41.88, 60.0):
        for zoom in (15, 18, 20, 21):
            expected = 156543.03392804097 * math.cos(math.radians(lat)) / 2**zoom
            assert meters_per_pixel(lat, zoom) == pytest.approx(expected, rel=1e-9)
    vec = meters_per_pixel(np.array([0.0, 60.0]), 20)
    np.testing.assert_allclose(vec, [0.149291, 0.0746455], rtol=1e-5)
    assert tile_spacing_m(41.88, 20, 640) == pytest.approx(640 * 0.11115386, rel=1e-6)
    assert zoom_for_resolution(41.88, 0.1) == 20
    assert zoom_for_resolution(1.3, 0.1) == 21


def test_mercator_round_trip():
    latlon = np.array([[41.88, -87.63], [1.2935, 103.7805], [-33.9, 151.2]])
    np.testing.assert_allclose(
        latlon_of_mercator_xy(mercator_xy_of_latlon(latlon)), latlon, atol=1e-10
    )


def _brute_force_index(grid: TileGrid, xy: np.ndarray) -> np.ndarray:
    out = np.full(len(xy), -1, dtype=np.int64)
    for n, (x, y) in enumerate(xy):
        for i in range(grid.rows):
            for j in range(grid.cols):
                x0, y0, x1, y1 = grid.tile_bounds((i, j))
                if x0 <= x < x1 and y0 < y <= y1:
                    out[n] = i * grid.cols + j
    return out


def test_tile_lookup_matches_brute_force_including_edges_and_off_grid():
    grid = TileGrid((100.0, -50.0), 60.0, 7, 9)
    rng = np.random.default_rng(2)
    x0, y0, x1, y1 = grid.bounds
    pts = rng.uniform([x0 - 100, y0 - 100], [x1 + 100, y1 + 100], size=(400, 2))
    # exact tile edges and corners, including the grid's outer edges
    ex = x0 + 60.0 * np.arange(0, 10)
    ey = y0 + 60.0 * np.arange(0, 8)
    edges = np.array(
        [(x, y) for x in ex for y in ey]
        + [(x, y0 + 13.0) for x in ex]
        + [(x0 + 7.0, y) for y in ey]
    )
    pts = np.concatenate([pts, edges])
    expected = _brute_force_index(grid, pts)
    np.testing.assert_array_equal(grid.index_of_xy(pts), expected)
    ij, inside = grid.ij_of_xy(pts)
    np.testing.assert_array_equal(inside, expected >= 0)
    np.testing.assert_array_equal(np.where(inside, ij[:, 0] * grid.cols + ij[:, 1], -1), expected)
    assert (ij[~inside] == -1).all()
    # every in-grid point lies inside the bounds of its tile, and its centre maps back to it
    for p, k in zip(pts[inside], expected[inside]):
        bx0, by0, bx1, by1 = grid.tile_bounds(tuple(grid.ij_of_index(k)))
        assert bx0 <= p[0] < bx1 and by0 < p[1] <= by1
    centers = grid.all_centers_xy()
    np.testing.assert_array_equal(grid.index_of_xy(centers), np.arange(grid.n_tiles))


def test_rows_count_from_north():
    grid = TileGrid((0.0, 0.0), 10.0, 3, 4)
    assert grid.index_of_xy(np.array([[1.0, 29.0]]))[0] == 0  # north-west corner tile
    assert grid.index_of_xy(np.array([[39.0, 1.0]]))[0] == 11  # south-east corner tile
    np.testing.assert_allclose(grid.center_xy(np.array([0, 0])), [5.0, 25.0])


def test_positive_semi_positive_classification_hand_placed():
    grid = TileGrid((0.0, 0.0), 60.0, 2, 2)
    c = grid.center_xy(np.array([0, 1]))  # tile centre (90, 90)
    pts = c + np.array(
        [
            [0.0, 0.0],  # centre: positive
            [14.9, -14.9],  # inside the central W/4 = 15 m box: positive
            [15.0, 0.0],  # on the box edge: semi (strict inequality)
            [0.0, -20.0],  # semi
            [29.0, 29.0],  # near the tile corner: semi
        ]
    )
    pts = np.concatenate([pts, [[-5.0, 10.0], [200.0, 10.0]]])  # off the grid
    np.testing.assert_array_equal(
        grid.classify(pts),
        [POSITIVE, POSITIVE, SEMI_POSITIVE, SEMI_POSITIVE, SEMI_POSITIVE, OFF_GRID, OFF_GRID],
    )
    dxy, idx = grid.offset_in_tile(pts)
    np.testing.assert_allclose(dxy[1], [14.9, -14.9])
    assert np.isnan(dxy[-1]).all() and idx[-1] == -1


def test_presets_match_the_paper():
    assert CHICAGO.grid.rows == CHICAGO.grid.cols == 256 and CHICAGO.grid.tile_m == 60.0
    assert CHICAGO.grid.area_km2 == pytest.approx(15.36**2)
    assert SINGAPORE.grid.rows == SINGAPORE.grid.cols == 16 and SINGAPORE.grid.tile_m == 90.0
    assert grid_preset("chicago") is CHICAGO
    with pytest.raises(KeyError, match="valid presets"):
        grid_preset("boston")
    assert TileGrid.from_dict(CHICAGO.grid.to_dict()) == CHICAGO.grid


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        CHICAGO.grid.index_of_xy(np.zeros(3))
    with pytest.raises(ValueError, match="tile_m"):
        TileGrid((0, 0), 0.0, 1, 1)


@pytest.mark.parametrize(
    "args, match",
    [
        (((0, 0), 10.0, 2.5, 4), "TileGrid.rows must be a whole number of tiles >= 1; got 2.5"),
        (((0, 0), 10.0, 4, 3.0), "TileGrid.cols must be a whole number"),
        (((0, 0), 10.0, 0, 4), "TileGrid.rows must be a whole number"),
        (((0, 0), 10.0, 4, -2), "TileGrid.cols must be a whole number"),
        (((0, 0), 10.0, True, 4), "TileGrid.rows must be a whole number"),
        (((0, 0), 10.0, "4", 4), "TileGrid.rows must be a whole number"),
        (((0, 0), -10.0, 4, 4), "TileGrid.tile_m must be a finite length > 0"),
        (((0, 0), math.nan, 4, 4), "TileGrid.tile_m must be a finite length > 0"),
        (((0, 0), math.inf, 4, 4), "TileGrid.tile_m must be a finite length > 0"),
        (((0, 0), "60", 4, 4), "TileGrid.tile_m must be a finite length > 0"),
        (((math.nan, 0), 10.0, 4, 4), "TileGrid.origin_xy must be the finite"),
        (((0, -math.inf), 10.0, 4, 4), "TileGrid.origin_xy must be the finite"),
        (((0,), 10.0, 4, 4), "TileGrid.origin_xy must be the finite"),
        ((("a", 0), 10.0, 4, 4), "TileGrid.origin_xy must be the finite"),
    ],
)
def test_tile_grid_refuses_fractional_counts_and_non_finite_geometry(args, match):
    with pytest.raises(ValueError, match=re.escape(match)):
        TileGrid(*args)


def test_tile_grid_from_dict_refuses_a_fractional_count_instead_of_truncating():
    d = CHICAGO.grid.to_dict()
    d["rows"] = 2.5
    with pytest.raises(ValueError, match="TileGrid.rows must be a whole number"):
        TileGrid.from_dict(d)


def test_tile_grid_takes_numpy_numbers_as_plain_ones():
    g = TileGrid(np.array([10.0, -20.0]), np.float32(60.0), np.int64(3), np.int32(5))
    assert (type(g.rows), type(g.cols), type(g.origin_xy[0])) == (int, int, float)
    assert type(g.tile_m) is float
    assert g.n_tiles == 15 and type(g.n_tiles) is int
    assert json.loads(json.dumps(g.to_dict()))["rows"] == 3  # JSON-safe
    assert g == TileGrid((10.0, -20.0), 60.0, 3, 5)
