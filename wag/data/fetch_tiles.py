"""Satellite tiles of an area from the Google Static Maps API, cached per tile, resumable.

Geometry (the choice documented for the paper's "about 60 m" tiles). The area is a
:class:`wag.geo.TileGrid` of square tiles of side ``tile_m`` in a :class:`wag.geo.LocalFrame`
(the presets ``chicago``, 256 x 256 tiles of 60 m, and ``singapore``, 16 x 16 of 90 m, or a
bounding box). Each tile is requested as one ``image_px`` x ``image_px`` Static Maps image
centred on the tile centre, at the zoom closest to ``target_m_per_px`` (0.1 m/px) that still
covers the tile everywhere on the grid: the footprint of an image at latitude ``lat`` and zoom
``z`` is ``image_px * C cos(lat) / (256 2^z)`` metres (Web Mercator, ``C`` the equatorial
circumference). Chicago: zoom 20, 0.1111 m/px, 71.1 m per image at 41.88 N, so each image is
centre-cropped to its 60 m tile (about 540 px) when read (:mod:`wag.world.real`); Singapore:
zoom 20, 0.149 m/px, 95.5 m per image, cropped to 90 m (603 px). The crop box is the tile's
edges mapped to Web Mercator pixels (:meth:`TilePlan.crop_box_px`), so crops abut exactly.
The crop also trims Google's logo strip when it is small enough.

Cache (``area_dir`` is ``<data root>/real/<area>``)::

    area_dir/tiles/<i>_<j>.png     the image as served, for tile (row i from north, column j
                                   from west)
    area_dir/tiles.json            grid, frame, zoom, size, crop per row, provenance, license note

Every file is written atomically after the whole body decoded; a tile already cached and
decoding completely is skipped, so rerunning an interrupted fetch resumes it.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from wag.data.fetch import STATIC_MAPS_PATH, ApiClient, FetchError
from wag.geo import (
    GRID_PRESETS,
    WEB_MERCATOR_EARTH_CIRCUMFERENCE_M,
    LocalFrame,
    TileGrid,
    mercator_xy_of_latlon,
    meters_per_pixel,
    zoom_for_resolution,
)
from wag.io import write_bytes, write_json

METADATA_FORMAT = "wag-real-tiles"
METADATA_VERSION = 1
LICENSE_NOTE = (
    "Google Maps Platform imagery: use is governed by the Google Maps Platform Terms of Service "
    "(https://cloud.google.com/maps-platform/terms). Keep attribution, do not redistribute the "
    "cached images, and respect the caching limits of the terms; wag stores them only for local "
    "research use."
)


@dataclass(frozen=True)
class TilePlan:
    """What to request for an area.

    Attributes:
        area: name of the area (folder name under ``<data root>/real``).
        frame: local metric frame; ``grid`` lives in it.
        grid: the full tile grid of the area.
        zoom: Static Maps zoom level.
        image_px: requested width and height (<= 640).
        scale: Static Maps ``scale`` (1 or 2).
        window: ``(i0, i1, j0, j1)`` half-open rows/columns of the grid to fetch.
        maptype: ``satellite``.
    """

    area: str
    frame: LocalFrame
    grid: TileGrid
    zoom: int
    image_px: int = 640
    scale: int = 1
    window: tuple[int, int, int, int] | None = None
    maptype: str = "satellite"

    @property
    def rows_cols(self) -> tuple[int, int, int, int]:
        return self.window if self.window is not None else (0, self.grid.rows, 0, self.grid.cols)

    def tiles(self) -> list[tuple[int, int]]:
        """``(i, j)`` of every tile to fetch, row-major."""
        i0, i1, j0, j1 = self.rows_cols
        return [(i, j) for i in range(i0, i1) for j in range(j0, j1)]

    def center_latlon(self, i: int, j: int) -> tuple[float, float]:
        """Latitude/longitude (degrees) of the centre of tile ``(i, j)``."""
        lat, lon = self.frame.latlon_of_xy(self.grid.center_xy(np.array([i, j])))
        return float(lat), float(lon)

    def m_per_px(self, lat_deg: float) -> float:
        """Ground resolution of the served image (per served pixel, i.e. divided by ``scale``)."""
        return float(meters_per_pixel(lat_deg, self.zoom)) / self.scale

    def crop_box_px(self, i: int) -> tuple[float, float, float, float]:
        """Footprint of a tile of row ``i`` inside its served image: ``(left, top, right, bottom)``
        pixel edges (floats; the image spans ``[0, image_px * scale]`` both ways).

        The tile's edges (in the local frame) go to lat/lon and then to Web Mercator pixels in
        closed form, so adjacent crops abut exactly and a mosaic of them has no seam. The box
        is about ``tile_m / m_per_px`` wide (it differs by the frame's small distortion, well
        under 1 % on a 15 km grid); it depends on the row only.
        """
        x0, y0, x1, y1 = self.grid.tile_bounds((i, 0))
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        ll = self.frame.latlon_of_xy(np.array([[cx, cy], [x0, y1], [x1, y0]]))
        m = mercator_xy_of_latlon(ll) * (
            256 * 2.0**self.zoom * self.scale / WEB_MERCATOR_EARTH_CIRCUMFERENCE_M
        )
        half = self.image_px * self.scale / 2
        (mx, my), (mx0, my1), (mx1, my0) = m
        return (half + mx0 - mx, half - (my1 - my), half + mx1 - mx, half + (my - my0))

    def params(self, i: int, j: int) -> dict[str, str]:
        lat, lon = self.center_latlon(i, j)
        return {
            "center": f"{lat:.7f},{lon:.7f}",
            "zoom": str(self.zoom),
            "size": f"{self.image_px}x{self.image_px}",
            "scale": str(self.scale),
            "maptype": self.maptype,
            "format": "png",
        }


def choose_zoom(
    lat_deg: float,
    lat_extreme_deg: float,
    tile_m: float,
    image_px: int = 640,
    target_m_per_px: float = 0.1,
) -> int:
    """The zoom nearest ``target_m_per_px`` at ``lat_deg`` whose image still covers ``tile_m`` at
    ``lat_extreme_deg`` (the grid's latitude farthest from the equator)."""
    z = zoom_for_resolution(lat_deg, target_m_per_px)
    while image_px * meters_per_pixel(lat_extreme_deg, z) < tile_m:
        z -= 1
        if z < 0:
            raise FetchError(
                f"tile_m={tile_m} m is wider than a whole {image_px} px image at zoom 0"
            )
    return z


def bbox_grid(
    bbox: tuple[float, float, float, float], tile_m: float
) -> tuple[LocalFrame, TileGrid]:
    """``(lat_min, lon_min, lat_max, lon_max)`` -> frame at the south-west corner and the grid
    covering it."""
    lat_min, lon_min, lat_max, lon_max = bbox
    if not (-85 < lat_min < lat_max < 85 and -180 <= lon_min < lon_max <= 180):
        raise FetchError(
            f"bounding box {bbox} must be lat_min,lon_min,lat_max,lon_max with min < max"
        )
    frame = LocalFrame(lat_min, lon_min)
    w, h = frame.xy_of_latlon(np.array([lat_max, lon_max]))
    return frame, TileGrid(
        (0.0, 0.0), tile_m, max(1, math.ceil(h / tile_m)), max(1, math.ceil(w / tile_m))
    )


def plan_area(
    area: str,
    bbox: tuple[float, float, float, float] | None = None,
    tile_m: float | None = None,
    window: tuple[int, int, int, int] | None = None,
    image_px: int = 640,
    scale: int = 1,
    target_m_per_px: float = 0.1,
    name: str | None = None,
) -> TilePlan:
    """Plan the fetch of a preset area (``chicago``, ``singapore``) or of a bounding box.

    ``window`` restricts the fetch to rows ``i0:i1`` and columns ``j0:j1`` of the grid.
    """
    if bbox is not None:
        if tile_m is None:
            raise FetchError("a bounding box needs --tile-m (the tile side in metres, e.g. 60)")
        frame, grid = bbox_grid(bbox, tile_m)
    elif area in GRID_PRESETS:
        preset = GRID_PRESETS[area]
        frame, grid = preset.frame, preset.grid
        if tile_m is not None and tile_m != grid.tile_m:
            raise FetchError(
                f"area {area!r} has {grid.tile_m} m tiles; drop --tile-m or give --bbox"
            )
    else:
        raise FetchError(
            f"unknown area {area!r}: use a preset {sorted(GRID_PRESETS)} or give --bbox"
        )
    if not 1 <= image_px <= 640 or scale not in (1, 2):
        raise FetchError(f"image_px must be in [1, 640] and scale 1 or 2; got {image_px}, {scale}")
    if window is not None:
        i0, i1, j0, j1 = window
        if not (0 <= i0 < i1 <= grid.rows and 0 <= j0 < j1 <= grid.cols):
            raise FetchError(f"window {window} is not inside the {grid.rows} x {grid.cols} grid")
    corners = frame.latlon_of_xy(
        np.array([[grid.bounds[0], grid.bounds[1]], [grid.bounds[2], grid.bounds[3]]])
    )
    lat_mid = float(
        frame.latlon_of_xy(grid.center_xy(np.array([grid.rows // 2, grid.cols // 2])))[0]
    )
    lat_ext = float(corners[np.argmax(np.abs(corners[:, 0])), 0])
    zoom = choose_zoom(lat_mid, lat_ext, grid.tile_m, image_px, target_m_per_px)
    return TilePlan(name or area, frame, grid, zoom, image_px, scale, window)


def tile_path(area_dir: Path, i: int, j: int) -> Path:
    return Path(area_dir) / "tiles" / f"{i}_{j}.png"


def decode_image(body: bytes, size: tuple[int, int] | None = None) -> Image.Image:
    """Decode an image completely (raises ``ValueError`` if truncated, corrupt or of the wrong
    size)."""
    try:
        im = Image.open(io.BytesIO(body))
        im.load()
    except Exception as exc:  # noqa: BLE001 - PIL raises many types for bad data
        raise ValueError(f"not a complete image ({type(exc).__name__}: {exc})") from None
    if size is not None and im.size != size:
        raise ValueError(f"image is {im.size[0]} x {im.size[1]} px, expected {size[0]} x {size[1]}")
    return im


def cached_ok(path: Path, size: tuple[int, int] | None = None) -> bool:
    """Whether ``path`` exists and decodes completely (at ``size``, if given)."""
    try:
        decode_image(path.read_bytes(), size)
        return True
    except (OSError, ValueError):
        return False


def metadata(plan: TilePlan, client: ApiClient | None, complete: bool) -> dict:
    """The ``tiles.json`` document (no key: only the redacted base URL)."""
    i0, i1, j0, j1 = plan.rows_cols
    return {
        "format": METADATA_FORMAT,
        "version": METADATA_VERSION,
        "area": plan.area,
        "complete": complete,
        "frame": {"lat0_deg": plan.frame.lat0_deg, "lon0_deg": plan.frame.lon0_deg},
        "grid": plan.grid.to_dict(),
        "window": [i0, i1, j0, j1],
        "zoom": plan.zoom,
        "image_px": plan.image_px,
        "scale": plan.scale,
        "maptype": plan.maptype,
        "crop_box_px_by_row": {str(i): list(plan.crop_box_px(i)) for i in range(i0, i1)},
        "provenance": {
            "api": "Google Maps Static API",
            "endpoint": (client.base_url if client is not None else "") + STATIC_MAPS_PATH,
            "fetched_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        },
        "license": LICENSE_NOTE,
    }


#: What must not change between two fetches into one folder (the window may).
PLAN_KEYS = ("area", "frame", "grid", "zoom", "image_px", "scale", "maptype")


def check_same_plan(area_dir: Path, plan: TilePlan) -> None:
    """Refuse to mix tiles of another grid, zoom or size into a cache folder."""
    path = Path(area_dir) / "tiles.json"
    if not path.is_file():
        return
    old = json.loads(path.read_text())
    new = metadata(plan, None, complete=False)
    diff = [k for k in PLAN_KEYS if old.get(k) != new[k]]
    if diff:
        raise FetchError(
            f"{area_dir} holds tiles fetched with other {diff} "
            f"({', '.join(f'{k}={old.get(k)}' for k in diff)}); "
            "fetch into another --out folder or delete that one"
        )


@dataclass
class FetchReport:
    fetched: int = 0
    skipped: int = 0
    total: int = 0


def fetch_tiles(
    plan: TilePlan,
    area_dir: str | Path,
    client: ApiClient,
    progress: bool = True,
    on_tile: Callable[[int, int], None] | None = None,
) -> FetchReport:
    """Fetch every tile of ``plan`` not yet cached under ``area_dir``; returns the counts.

    ``on_tile(i, j)`` is called after each tile is on disk (tests interrupt through it).
    """
    area_dir = Path(area_dir)
    size = (plan.image_px * plan.scale,) * 2
    check_same_plan(area_dir, plan)
    write_json(area_dir / "tiles.json", metadata(plan, client, complete=False))
    report = FetchReport(total=len(plan.tiles()))
    todo = []
    for i, j in plan.tiles():
        if cached_ok(tile_path(area_dir, i, j), size):
            report.skipped += 1
        else:
            todo.append((i, j))
    for i, j in tqdm(todo, desc=f"tiles {plan.area}", unit="tile", disable=not progress):
        body, im = client.get(
            STATIC_MAPS_PATH, plan.params(i, j), lambda b: decode_image(b, size), f"tile ({i}, {j})"
        )
        if im.format != "PNG":
            buf = io.BytesIO()
            im.save(buf, format="PNG")
            body = buf.getvalue()
        write_bytes(tile_path(area_dir, i, j), body)
        report.fetched += 1
        if on_tile is not None:
            on_tile(i, j)
    write_json(area_dir / "tiles.json", metadata(plan, client, complete=True))
    return report
