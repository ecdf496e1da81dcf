"""Geometry everything stands on: a local metric frame, Web Mercator helpers and the tile grid.

Conventions (used across the whole package):

* ``xy`` is metres in a local east/north frame: ``x`` east, ``y`` north, shape ``(..., 2)``.
* ``ij`` is a tile index pair: ``i`` the row counted from the **north** edge, ``j`` the column
  counted from the **west** edge, so that an array of per-tile values reshaped to
  ``(rows, cols)`` is an image with north up.
* A flat tile index is ``i * cols + j``.
* Tile ``(i, j)`` covers ``x in [x_min + j W, x_min + (j + 1) W)`` and
  ``y in (y_max - (i + 1) W, y_max - i W]`` (half-open, so every point of the grid's
  closed-open extent belongs to exactly one tile). Points outside get ``-1``.

The positive / semi-positive classification follows the paper (Section "Satellite Image
Database", Fig. pos_semi): a ground location is *positive* for its tile when both
``|dx|`` and ``|dy|`` from the tile centre are under ``W / 4`` (the central half of the tile),
and *semi-positive* anywhere else inside the tile.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

#: WGS84 ellipsoid.
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

#: Web Mercator uses a sphere of the WGS84 semi-major axis.
WEB_MERCATOR_EARTH_CIRCUMFERENCE_M = 2.0 * math.pi * WGS84_A

OFF_GRID = 0
POSITIVE = 1
SEMI_POSITIVE = 2


# ---------------------------------------------------------------------------------------------
# Local metric frame
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LocalFrame:
    """Local tangent plane (equirectangular on WGS84) about an origin latitude/longitude.

    ``x = (lon - lon0) * N(lat0) cos(lat0)``, ``y = (lat - lat0) * M(lat0)`` with ``M`` and
    ``N`` the meridional and prime-vertical radii of curvature at the origin. Inverse is exact
    for this map. Against the true geodesic, the error grows roughly quadratically with the
    distance from the origin: at 10 km from the origin (the corners of a 20 km box centred on
    it) it stays under about 2 m at mid latitudes (under 0.02 %), far below a 60 m tile.
    The round trip lat/lon -> xy -> lat/lon is exact to floating-point precision.
    """

    lat0_deg: float
    lon0_deg: float

    @property
    def _radii(self) -> tuple[float, float]:
        phi = math.radians(self.lat0_deg)
        s2 = math.sin(phi) ** 2
        n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s2)
        m = WGS84_A * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2) ** 1.5
        return m, n

    def xy_of_latlon(self, latlon_deg: np.ndarray) -> np.ndarray:
        """``(..., 2)`` lat/lon degrees -> ``(..., 2)`` float64 east/north metres."""
        latlon = np.asarray(latlon_deg, dtype=np.float64)
        if latlon.shape[-1] != 2:
            raise ValueError(
                f"latlon_deg must have a last axis of size 2 (lat, lon); got shape {latlon.shape}"
            )
        m, n = self._radii
        cos0 = math.cos(math.radians(self.lat0_deg))
        x = np.radians(latlon[..., 1] - self.lon0_deg) * n * cos0
        y = np.radians(latlon[..., 0] - self.lat0_deg) * m
        return np.stack([x, y], axis=-1)

    def latlon_of_xy(self, xy: np.ndarray) -> np.ndarray:
        """``(..., 2)`` east/north metres -> ``(..., 2)`` float64 lat/lon degrees."""
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape[-1] != 2:
            raise ValueError(
                f"xy must have a last axis of size 2 (east, north); got shape {xy.shape}"
            )
        m, n = self._radii
        cos0 = math.cos(math.radians(self.lat0_deg))
        lat = self.lat0_deg + np.degrees(xy[..., 1] / m)
        lon = self.lon0_deg + np.degrees(xy[..., 0] / (n * cos0))
        return np.stack([lat, lon], axis=-1)


def haversine_m(
    latlon_a: np.ndarray, latlon_b: np.ndarray, radius_m: float = 6371008.8
) -> np.ndarray:
    """Great-circle distance in metres between ``(..., 2)`` lat/lon degree arrays (mean radius)."""
    a = np.radians(np.asarray(latlon_a, dtype=np.float64))
    b = np.radians(np.asarray(latlon_b, dtype=np.float64))
    dlat = b[..., 0] - a[..., 0]
    dlon = b[..., 1] - a[..., 1]
    h = np.sin(dlat / 2) ** 2 + np.cos(a[..., 0]) * np.cos(b[..., 0]) * np.sin(dlon / 2) ** 2
    return 2.0 * radius_m * np.arcsin(np.sqrt(h))


# ---------------------------------------------------------------------------------------------
# Web Mercator
# ---------------------------------------------------------------------------------------------


def meters_per_pixel(
    lat_deg: float | np.ndarray, zoom: int | float, tile_px: int = 256
) -> np.ndarray | float:
    """Ground resolution of Web Mercator imagery: ``C cos(lat) / (tile_px 2^zoom)`` metres/pixel.

    ``C`` is the equatorial circumference (2 pi 6378137 m). Example: 0.1116 m/px at zoom 20 and
    latitude 41.88 deg (Chicago), the resolution the paper's network was trained at (~0.1 m/px).
    """
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    out = WEB_MERCATOR_EARTH_CIRCUMFERENCE_M * np.cos(lat) / (tile_px * 2.0**zoom)
    return float(out) if np.ndim(out) == 0 else out


def tile_spacing_m(lat_deg: float, zoom: int, image_px: int, scale: int = 1) -> float:
    """Ground width in metres of a ``image_px``-wide Static Maps image at ``zoom`` and ``lat_deg``.

    With ``scale = 2`` the API returns twice the pixels for the same ground footprint, so the
    footprint is ``image_px * meters_per_pixel(lat, zoom)`` whatever the scale. Adjacent,
    non-overlapping tiles are spaced by this width.
    """
    del scale  # footprint does not depend on the pixel scale
    return float(image_px * meters_per_pixel(lat_deg, zoom))


def zoom_for_resolution(lat_deg: float, target_m_per_px: float) -> int:
    """Integer zoom whose resolution at ``lat_deg`` is closest to ``target_m_per_px`` (in log)."""
    z = math.log2(
        WEB_MERCATOR_EARTH_CIRCUMFERENCE_M
        * math.cos(math.radians(lat_deg))
        / (256 * target_m_per_px)
    )
    return int(round(z))


def mercator_xy_of_latlon(latlon_deg: np.ndarray) -> np.ndarray:
    """Spherical Web Mercator (EPSG:3857) metres for ``(..., 2)`` lat/lon degrees."""
    latlon = np.asarray(latlon_deg, dtype=np.float64)
    x = WGS84_A * np.radians(latlon[..., 1])
    y = WGS84_A * np.log(np.tan(math.pi / 4 + np.radians(latlon[..., 0]) / 2))
    return np.stack([x, y], axis=-1)


def latlon_of_mercator_xy(mxy: np.ndarray) -> np.ndarray:
    """Inverse of :func:`mercator_xy_of_latlon`."""
    mxy = np.asarray(mxy, dtype=np.float64)
    lon = np.degrees(mxy[..., 0] / WGS84_A)
    lat = np.degrees(2 * np.arctan(np.exp(mxy[..., 1] / WGS84_A)) - math.pi / 2)
    return np.stack([lat, lon], axis=-1)


# ---------------------------------------------------------------------------------------------
# Tile grid
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TileGrid:
    """A regular grid of ``rows x cols`` square tiles of side ``tile_m`` metres.

    ``origin_xy`` is the **south-west** corner ``(x_min, y_min)`` in the local frame. Rows are
    counted from the north edge (see the module docstring for the exact half-open cells).
    ``rows`` and ``cols`` must be integers >= 1 (numpy integers are stored as ``int``),
    ``tile_m`` a finite length > 0 and ``origin_xy`` finite; anything else is a ``ValueError``.
    """

    origin_xy: tuple[float, float]
    tile_m: float
    rows: int
    cols: int

    def __post_init__(self) -> None:
        for name in ("rows", "cols"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
                raise ValueError(f"TileGrid.{name} must be a whole number of tiles >= 1; got {v!r}")
            object.__setattr__(self, name, int(v))  # numpy integers -> int (JSON-safe)
        m = self.tile_m
        if isinstance(m, bool) or not isinstance(m, numbers.Real) or not (0 < m < math.inf):
            raise ValueError(f"TileGrid.tile_m must be a finite length > 0 in metres; got {m!r}")
        if isinstance(m, np.generic):  # numpy scalar -> the Python number (JSON-safe)
            object.__setattr__(self, "tile_m", m.item())
        try:
            x0, y0 = (float(v) for v in self.origin_xy)
        except (TypeError, ValueError):
            x0 = y0 = math.nan
        if not (math.isfinite(x0) and math.isfinite(y0)):
            raise ValueError(
                "TileGrid.origin_xy must be the finite (x, y) metres of the south-west corner; "
                f"got {self.origin_xy!r}"
            )
        object.__setattr__(self, "origin_xy", (x0, y0))

    # -- extent ---------------------------------------------------------------------------
    @property
    def n_tiles(self) -> int:
        return self.rows * self.cols

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` in metres."""
        x0, y0 = self.origin_xy
        return (x0, y0, x0 + self.cols * self.tile_m, y0 + self.rows * self.tile_m)

    @property
    def width_m(self) -> float:
        return self.cols * self.tile_m

    @property
    def height_m(self) -> float:
        return self.rows * self.tile_m

    @property
    def area_km2(self) -> float:
        return self.width_m * self.height_m / 1e6

    # -- lookups --------------------------------------------------------------------------
    def ij_of_xy(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tile indices of points.

        Args:
            xy: ``(N, 2)`` east/north metres (any float dtype).

        Returns:
            ``(ij, inside)``: ``ij`` ``(N, 2)`` int64 ``(row, col)``, ``-1`` in both columns for
            points off the grid; ``inside`` ``(N,)`` bool.
        """
        xy = np.asarray(xy)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"xy must have shape (N, 2); got {xy.shape}")
        x_min, _, _, y_max = self.bounds
        j = np.floor((xy[:, 0] - x_min) / self.tile_m)
        i = np.floor((y_max - xy[:, 1]) / self.tile_m)
        inside = (i >= 0) & (i < self.rows) & (j >= 0) & (j < self.cols)
        ij = np.stack([i, j], axis=1)
        ij = np.where(inside[:, None], ij, -1).astype(np.int64)
        return ij, inside

    def index_of_xy(self, xy: np.ndarray) -> np.ndarray:
        """``(N,)`` int64 flat tile index ``i * cols + j`` of each point, ``-1`` off the grid.

        This is the hot lookup of the particle filter, so it avoids the ``(N, 2)`` temporary.
        """
        xy = np.asarray(xy)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"xy must have shape (N, 2); got {xy.shape}")
        x_min, _, _, y_max = self.bounds
        j = np.floor((xy[:, 0] - x_min) * (1.0 / self.tile_m))
        i = np.floor((y_max - xy[:, 1]) * (1.0 / self.tile_m))
        inside = (i >= 0) & (i < self.rows) & (j >= 0) & (j < self.cols)
        idx = i * self.cols + j
        return np.where(inside, idx, -1).astype(np.int64)

    def ij_of_index(self, index: np.ndarray | int) -> np.ndarray:
        """Flat index -> ``(..., 2)`` int64 ``(row, col)``."""
        index = np.asarray(index, dtype=np.int64)
        if np.any((index < 0) | (index >= self.n_tiles)):
            raise ValueError(
                f"tile index out of range [0, {self.n_tiles}); got values in "
                f"[{index.min()}, {index.max()}]"
            )
        return np.stack(np.divmod(index, self.cols), axis=-1)

    def center_xy(self, ij: np.ndarray) -> np.ndarray:
        """Centre of tiles ``(..., 2)`` int ``(row, col)`` -> ``(..., 2)`` float64 metres."""
        ij = np.asarray(ij)
        x_min, _, _, y_max = self.bounds
        x = x_min + (ij[..., 1] + 0.5) * self.tile_m
        y = y_max - (ij[..., 0] + 0.5) * self.tile_m
        return np.stack([x, y], axis=-1).astype(np.float64)

    def center_xy_of_index(self, index: np.ndarray | int) -> np.ndarray:
        """Centre of tiles given flat indices -> ``(..., 2)`` float64 metres."""
        return self.center_xy(self.ij_of_index(index))

    def all_centers_xy(self) -> np.ndarray:
        """``(n_tiles, 2)`` float64 centres in flat-index order."""
        return self.center_xy_of_index(np.arange(self.n_tiles))

    def tile_bounds(self, ij: tuple[int, int]) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of one tile."""
        i, j = int(ij[0]), int(ij[1])
        if not (0 <= i < self.rows and 0 <= j < self.cols):
            raise ValueError(f"tile {ij} is off the {self.rows} x {self.cols} grid")
        x_min, _, _, y_max = self.bounds
        x0 = x_min + j * self.tile_m
        y1 = y_max - i * self.tile_m
        return (x0, y1 - self.tile_m, x0 + self.tile_m, y1)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: which points lie on the grid."""
        return self.index_of_xy(xy) >= 0

    # -- offsets and the paper's pair classes -------------------------------------------------
    def offset_in_tile(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Offset of each point from the centre of the tile it stands in.

        Returns ``(dxy, index)``: ``dxy`` ``(N, 2)`` float64 metres (east, north; NaN off the
        grid) and the flat tile index ``(N,)`` (``-1`` off the grid).
        """
        index = self.index_of_xy(xy)
        inside = index >= 0
        dxy = np.full((len(index), 2), np.nan)
        dxy[inside] = np.asarray(xy, dtype=np.float64)[inside] - self.center_xy_of_index(
            index[inside]
        )
        return dxy, index

    def classify(self, xy: np.ndarray) -> np.ndarray:
        """``(N,)`` int8: :data:`POSITIVE` (both ``|dx|, |dy| < W/4``), :data:`SEMI_POSITIVE`
        (elsewhere inside the tile) or :data:`OFF_GRID`."""
        dxy, index = self.offset_in_tile(xy)
        out = np.full(len(index), OFF_GRID, dtype=np.int8)
        inside = index >= 0
        central = np.all(np.abs(dxy[inside]) < self.tile_m / 4.0, axis=1)
        out[inside] = np.where(central, POSITIVE, SEMI_POSITIVE)
        return out

    def to_dict(self) -> dict:
        return {
            "origin_xy": list(self.origin_xy),
            "tile_m": self.tile_m,
            "rows": self.rows,
            "cols": self.cols,
        }

    @classmethod
    def from_dict(cls, d: dict) -> TileGrid:
        return cls(
            origin_xy=tuple(d["origin_xy"]),
            tile_m=float(d["tile_m"]),
            rows=d["rows"],  # not int(): a fractional count is refused, not truncated
            cols=d["cols"],
        )


# ---------------------------------------------------------------------------------------------
# The paper's two grids
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GridPreset:
    """A named grid with the lat/lon of its local frame's origin (the grid's south-west corner)."""

    name: str
    grid: TileGrid
    frame: LocalFrame


#: Chicago (Section RESULTS): 256 x 256 non-overlapping tiles of about 60 m, 15.36 km square
#: (about 236 km^2). South-west corner near 41.81 N, 87.72 W.
CHICAGO = GridPreset("chicago", TileGrid((0.0, 0.0), 60.0, 256, 256), LocalFrame(41.812, -87.724))
#: Singapore One-North: 16 x 16 tiles of about 90 m (1.44 km square).
SINGAPORE = GridPreset(
    "singapore", TileGrid((0.0, 0.0), 90.0, 16, 16), LocalFrame(1.2935, 103.7805)
)

#: The training styles' cities (VIGOR's other three; synthetic only, never an experiment's map):
#: 128 x 128 tiles of 60 m, 7.68 km square, each with its city's lat/lon for the local frame.
MANHATTAN = GridPreset(
    "manhattan", TileGrid((0.0, 0.0), 60.0, 128, 128), LocalFrame(40.700, -74.020)
)
SEATTLE = GridPreset("seattle", TileGrid((0.0, 0.0), 60.0, 128, 128), LocalFrame(47.560, -122.420))
SAN_FRANCISCO = GridPreset(
    "sanfrancisco", TileGrid((0.0, 0.0), 60.0, 128, 128), LocalFrame(37.700, -122.510)
)

GRID_PRESETS: dict[str, GridPreset] = {
    p.name: p for p in (CHICAGO, SINGAPORE, MANHATTAN, SEATTLE, SAN_FRANCISCO)
}


def grid_preset(name: str) -> GridPreset:
    """Look up a grid preset by name (:data:`GRID_PRESETS`: ``chicago``, ``singapore`` and the
    training styles ``manhattan``, ``seattle``, ``sanfrancisco``)."""
    try:
        return GRID_PRESETS[name]
    except KeyError:
        raise KeyError(
            f"unknown grid preset {name!r}; valid presets: {sorted(GRID_PRESETS)}"
        ) from None
