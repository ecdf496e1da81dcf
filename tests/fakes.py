"""Stand-ins for outside data the tests build in place (helpers, not tests).

- A fetched area: :class:`FakeApi`, a duck-typed :class:`wag.data.fetch.ApiClient` rendering
  each Static Maps image from the known orthophoto :func:`truth` through closed-form Web
  Mercator (so a crop or mosaic error shows up as a colour error), and :data:`WINDOW`, the part
  of the Singapore grid the ``area`` fixture fetches.
- A VIGOR folder: :func:`build_vigor` writes 4 cities in VIGOR's exact layout and split-file
  format; :data:`CENTRES`, :data:`LATTICE`, :data:`PANOS`, :data:`TRAIN` and :data:`TEST` say
  what it holds.

The fixtures using them (``area``, ``vigor``) are in ``conftest.py``.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
from PIL import Image

from wag.data.vigor import CITIES, METERS_PER_PIXEL

WINDOW = (2, 5, 3, 7)  # rows 2-4, columns 3-6 of the Singapore grid: 3 x 4 tiles of 90 m


def truth(xy: np.ndarray) -> np.ndarray:
    """Smooth ground-truth colours ``(..., 3)`` float of points ``(..., 2)`` metres."""
    x, y = xy[..., 0], xy[..., 1]
    return np.stack(
        [
            128 + 100 * np.sin(2 * np.pi * x / 210),
            128 + 100 * np.sin(2 * np.pi * y / 170),
            128 + 60 * np.sin(2 * np.pi * (x + y) / 330),
        ],
        axis=-1,
    )


class FakeApi:
    """Duck-typed :class:`wag.data.fetch.ApiClient` rendering Static Maps from :func:`truth`."""

    base_url = "http://fake"

    def __init__(self, frame):
        self.frame = frame
        self.calls = 0

    def get(self, path, params, validate, what):
        self.calls += 1
        if path.endswith("/metadata"):
            lat, lon = map(float, params["location"].split(","))
            body = json.dumps(
                {"status": "OK", "pano_id": f"id{self.calls}", "location": {"lat": lat, "lng": lon}}
            )
        elif path.endswith("/streetview"):
            h = float(params["heading"])
            px = int(params["size"].split("x")[0])
            img = np.full((px, px, 3), int(h) % 256, np.uint8)
            body = _png(img)
        else:
            lat, lon = map(float, params["center"].split(","))
            zoom, px = int(params["zoom"]), int(params["size"].split("x")[0])
            world = 256 * 2**zoom
            X = (lon + 180) / 360 * world  # closed-form Web Mercator, pixels
            Y = (1 - math.log(math.tan(math.pi / 4 + math.radians(lat) / 2)) / math.pi) / 2 * world
            cols, rows = np.meshgrid(
                np.arange(px) + 0.5 - px / 2 + X, np.arange(px) + 0.5 - px / 2 + Y
            )
            lons = cols / world * 360 - 180
            lats = np.degrees(np.arctan(np.sinh(np.pi * (1 - 2 * rows / world))))
            xy = self.frame.xy_of_latlon(np.stack([lats, lons], axis=-1))
            body = _png(np.clip(np.rint(truth(xy)), 0, 255).astype(np.uint8))
        body = body.encode() if isinstance(body, str) else body
        return body, validate(body)


def _png(img: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()


R_EARTH = 6371008.8
#: (city, approximate centre) of each fixture city.
CENTRES = {
    "NewYork": (40.7500, -73.9900),
    "Seattle": (47.6100, -122.3300),
    "SanFrancisco": (37.7800, -122.4100),
    "Chicago": (41.8800, -87.6300),
}
#: Satellites lie on a 3 x 3 lattice with a stride of half a footprint (320 px), as in VIGOR;
#: (lattice row, lattice column, row offset px, column offset px) of each panorama's positive.
LATTICE = 3
PANOS = [(0, 0, 100.0, -50.0), (1, 1, -30.5, 20.25), (1, 2, 7.0, 140.0)]
TRAIN, TEST = (0, 1), (2,)


def _shift(latlon: tuple[float, float], east_m: float, north_m: float) -> tuple[float, float]:
    """Move a point by metres on a sphere (independent of wag.geo)."""
    lat, lon = latlon
    return (
        lat + math.degrees(north_m / R_EARTH),
        lon + math.degrees(east_m / (R_EARTH * math.cos(math.radians(lat)))),
    )


def _metres(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    """East/north metres from ``b`` to ``a`` on a sphere."""
    return (
        math.radians(a[1] - b[1]) * R_EARTH * math.cos(math.radians(b[0])),
        math.radians(a[0] - b[0]) * R_EARTH,
    )


def _colour(seed: int, shape: tuple[int, int]) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(*shape, 3), dtype=np.uint8)


def build_vigor(root: Path) -> dict:
    """Write a VIGOR tree: 4 cities x 9 satellites (32 px PNG) x 3 panoramas (16 x 32 JPEG).

    Satellite ``(r, c)`` of the lattice is ``c`` strides east and ``r`` strides south of the city's
    first one. A panorama's four satellites are the 2 x 2 block of the lattice around it, the
    nearest (the positive) first. Returns the truth: per city, names, lat/lon and split lines.
    """
    truth: dict = {}
    for c, city in enumerate(CITIES):
        mpp = METERS_PER_PIXEL[city]
        stride = 320 * mpp
        (root / city / "satellite").mkdir(parents=True)
        (root / city / "panorama").mkdir(parents=True)
        (root / "splits" / city).mkdir(parents=True)
        sats = [
            _shift(CENTRES[city], stride * cc, -stride * rr)
            for rr in range(LATTICE)
            for cc in range(LATTICE)
        ]
        sat_names = [f"satellite_{lat:.9f}_{lon:.9f}.png" for lat, lon in sats]
        for s, name in enumerate(sat_names):
            Image.fromarray(_colour(100 * c + s, (32, 32))).save(root / city / "satellite" / name)
        lines, pano_names = [], []
        for p, (r0, c0, ro, co) in enumerate(PANOS):
            pos = r0 * LATTICE + c0
            loc = _shift(
                sats[pos], -co * mpp, -ro * mpp
            )  # row 320 + ro (south), column 320 - co (east)
            name = f"pano{c}{p}_id,{loc[0]:.9f},{loc[1]:.9f},.jpg"
            Image.fromarray(_colour(1000 + 10 * c + p, (16, 32))).save(
                root / city / "panorama" / name, quality=95
            )
            rows = (r0, r0 + 1) if ro > 0 else (r0 - 1, r0)  # the block around the location
            cols = (c0, c0 + 1) if co < 0 else (c0 - 1, c0)
            block = [pos] + [
                rr * LATTICE + cc for rr in rows for cc in cols if rr * LATTICE + cc != pos
            ]
            fields = [name]
            for s in block:
                dx, dy = _metres(loc, sats[s])
                fields += [sat_names[s], f"{-dy / mpp:.6f}", f"{-dx / mpp:.6f}"]
            lines.append(" ".join(fields))
            pano_names.append(name)
        sp = root / "splits" / city
        (sp / "satellite_list.txt").write_text("\n".join(sat_names) + "\n")
        (sp / "same_area_balanced_train.txt").write_text("\n".join(lines[i] for i in TRAIN) + "\n")
        (sp / "same_area_balanced_test.txt").write_text("\n".join(lines[i] for i in TEST) + "\n")
        (sp / "pano_label_balanced.txt").write_text("\n".join(lines) + "\n")
        truth[city] = {"sats": sat_names, "sat_latlon": sats, "panos": pano_names, "lines": lines}
    return truth
