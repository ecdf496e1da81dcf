"""360-degree north-aligned panoramas along a route, from the Street View Static API.

For each route point the free metadata endpoint gives the nearest panorama (id, snapped
location, date); perspective views of that panorama at ``n_headings`` headings
(``360 k / n`` degrees clockwise from north) times the ``pitches_deg`` (default 0 only: the
band within about 35 degrees of the horizon for 4 views of 90 degrees; add ``60, -60`` for
nearly the whole sphere), horizontal field of view ``fov_deg``, are fetched and re-projected into
one equirectangular panorama (full sphere, horizon at the middle row, as VIGOR's) by
:func:`assemble_panorama`; what no view sees is black.

Cache (``route_dir`` is ``<data root>/real/<area>/routes/<route>``)::

    route_dir/meta/<k>.json          the metadata answer of point k (no key)
    route_dir/views/<k>_<h>[_p<p>].<ext>
                                     view of point k at heading h (and pitch p) degrees, as served
    route_dir/pano/<k>.png           the assembled panorama
    route_dir/route.json             points (requested and snapped lat/lon, xy, pano id, date),
                                     settings

All writes are atomic and happen after the body decoded; reruns skip what is cached.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from wag.data.fetch import (
    STREETVIEW_METADATA_PATH,
    STREETVIEW_PATH,
    ApiClient,
    FetchError,
    InvalidKeyError,
)
from wag.data.fetch_tiles import LICENSE_NOTE, cached_ok, decode_image
from wag.geo import LocalFrame
from wag.io import write_bytes, write_json

ROUTE_FORMAT = "wag-real-route"


# ---------------------------------------------------------------------------------------------
# Pure geometry
# ---------------------------------------------------------------------------------------------


def pano_directions(out_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth and elevation (radians) of the pixel centres of an equirectangular panorama.

    Column ``c`` faces azimuth ``2 pi c / W`` (0 = north, clockwise), row ``r`` elevation
    ``pi/2 - pi (r + 0.5) / H``. Returns two ``(H, W)`` float64 arrays.
    """
    h, w = out_hw
    az = 2.0 * np.pi * np.arange(w) / w
    el = np.pi / 2 - np.pi * (np.arange(h) + 0.5) / h
    return np.broadcast_to(az[None, :], (h, w)), np.broadcast_to(el[:, None], (h, w))


def camera_axes(heading_deg: float, pitch_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and up unit vectors (east, north, up) of a camera at ``heading`` degrees
    clockwise from north, tilted ``pitch`` degrees up (no roll)."""
    h, p = math.radians(heading_deg), math.radians(pitch_deg)
    fwd = np.array([math.sin(h) * math.cos(p), math.cos(h) * math.cos(p), math.sin(p)])
    right = np.array([math.cos(h), -math.sin(h), 0.0])
    return fwd, right, np.cross(right, fwd)


def assemble_panorama(
    views: list[np.ndarray],
    headings_deg: list[float],
    fov_deg: float,
    out_hw: tuple[int, int],
    pitches_deg: list[float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Re-project pinhole views into a north-aligned equirectangular panorama.

    Args:
        views: ``n`` arrays ``(Hv, Wv, 3)`` uint8, view ``k`` looking at ``headings_deg[k]``
            (degrees clockwise from north), tilted up by ``pitches_deg[k]`` (default 0).
        fov_deg: horizontal field of view of each view (focal ``f = (Wv/2) / tan(fov/2)`` px).
        out_hw: ``(H, W)`` of the panorama.

    Returns:
        ``(pano, covered)``: ``(H, W, 3)`` uint8 (0 where no view sees) and ``(H, W)`` bool.
        Each pixel is sampled bilinearly from the view that sees it closest to its optical axis.
    """
    az, el = pano_directions(out_hw)
    d = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1).reshape(
        -1, 3
    )
    pitches = [0.0] * len(views) if pitches_deg is None else list(pitches_deg)
    if not len(views) == len(headings_deg) == len(pitches):
        raise ValueError(
            f"{len(views)} views, {len(headings_deg)} headings and {len(pitches)} pitches "
            "must match"
        )
    best = np.full(len(d), -np.inf)
    pano = np.zeros((len(d), 3), dtype=np.float64)
    for view, heading, pitch in zip(views, headings_deg, pitches):
        hv, wv = view.shape[:2]
        f = (wv / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
        fwd, right, up = camera_axes(heading, pitch)
        df = d @ fwd
        front = df > 1e-9
        safe = np.where(front, df, 1.0)
        u = wv / 2.0 + f * (d @ right) / safe  # pixel-edge coordinates
        v = hv / 2.0 - f * (d @ up) / safe
        take = front & (u >= 0) & (u <= wv) & (v >= 0) & (v <= hv) & (df > best)
        pano[take] = _bilinear(view.astype(np.float64), v[take] - 0.5, u[take] - 0.5)
        best[take] = df[take]
    covered = np.isfinite(best).reshape(out_hw)
    return np.clip(np.rint(pano), 0, 255).astype(np.uint8).reshape(*out_hw, 3), covered


def _bilinear(img: np.ndarray, r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Sample ``(H, W, C)`` at continuous pixel-centre coordinates (clamped at the border)."""
    h, w = img.shape[:2]
    r = np.clip(r, 0, h - 1)
    c = np.clip(c, 0, w - 1)
    r0 = np.minimum(np.floor(r).astype(np.int64), h - 2) if h > 1 else np.zeros(len(r), np.int64)
    c0 = np.minimum(np.floor(c).astype(np.int64), w - 2) if w > 1 else np.zeros(len(c), np.int64)
    fr, fc = (r - r0)[:, None], (c - c0)[:, None]
    r1, c1 = np.minimum(r0 + 1, h - 1), np.minimum(c0 + 1, w - 1)
    return (1 - fr) * ((1 - fc) * img[r0, c0] + fc * img[r0, c1]) + fr * (
        (1 - fc) * img[r1, c0] + fc * img[r1, c1]
    )


def resample_route(latlon: np.ndarray, frame: LocalFrame, spacing_m: float | None) -> np.ndarray:
    """Points every ``spacing_m`` metres along the polyline ``(N, 2)`` lat/lon (``None``: as
    given)."""
    latlon = np.asarray(latlon, dtype=np.float64)
    if latlon.ndim != 2 or latlon.shape[1] != 2 or len(latlon) < 1:
        raise FetchError(f"a route needs (N, 2) lat/lon points; got shape {latlon.shape}")
    if spacing_m is None or len(latlon) < 2:
        return latlon
    xy = frame.xy_of_latlon(latlon)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    t = np.arange(
        0.0, s[-1] + 1e-3, spacing_m
    )  # 1 mm slack: an end point exactly on the spacing counts
    out = np.stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])], axis=1)
    return frame.latlon_of_xy(out)


def _check_latlon(lat: float, lon: float, where: str) -> list[float]:
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise FetchError(f"{where}: latitude {lat:g} is outside [-90, 90]; lines are 'lat,lon'")
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise FetchError(f"{where}: longitude {lon:g} is outside [-180, 180]; lines are 'lat,lon'")
    return [lat, lon]


def read_route_file(path: str | Path) -> np.ndarray:
    """``(N, 2)`` lat/lon from a CSV of ``lat,lon`` lines (header optional) or a GeoJSON LineString.

    Every point is checked (latitude in [-90, 90], longitude in [-180, 180]); an error names the
    line of the CSV, or the coordinate's index in the GeoJSON.
    """
    path = Path(path)
    if not path.is_file():
        raise FetchError(f"route file {path} does not exist")
    if path.suffix.lower() in (".json", ".geojson"):
        try:
            doc = json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise FetchError(f"{path}: not JSON ({exc})") from None
        geom = doc.get("geometry", doc) if doc.get("type") == "Feature" else doc
        if not isinstance(geom, dict) or geom.get("type") != "LineString":
            raise FetchError(f"{path}: expected a GeoJSON LineString (or a Feature holding one)")
        points = []
        for k, coord in enumerate(geom.get("coordinates") or []):
            try:
                lon, lat = float(coord[0]), float(coord[1])
            except (TypeError, ValueError, IndexError):
                raise FetchError(f"{path}: coordinate {k} is not [lon, lat]: {coord!r}") from None
            points.append(_check_latlon(lat, lon, f"{path}: coordinate {k} ([lon, lat])"))
        return np.array(points, dtype=np.float64).reshape(-1, 2)
    rows = []
    with open(path, newline="") as fh:
        for n, row in enumerate(csv.reader(fh), start=1):
            if not row or row[0].strip().startswith("#"):
                continue
            try:
                lat, lon = float(row[0]), float(row[1])
            except (ValueError, IndexError):
                if rows or n > 1:
                    raise FetchError(f"{path}:{n}: expected 'lat,lon'; got {row}") from None
                continue  # a header line
            rows.append(_check_latlon(lat, lon, f"{path}:{n}"))
    return np.array(rows, dtype=np.float64).reshape(-1, 2)


# ---------------------------------------------------------------------------------------------
# Fetch
# ---------------------------------------------------------------------------------------------


def _metadata_json(body: bytes) -> dict:
    try:
        doc = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"metadata is not JSON ({exc})") from None
    if not isinstance(doc, dict) or "status" not in doc:
        raise ValueError("metadata has no 'status'")
    return doc


def fetch_route(
    points_latlon: np.ndarray,
    route_dir: str | Path,
    client: ApiClient,
    frame: LocalFrame,
    n_headings: int = 4,
    fov_deg: float = 90.0,
    view_px: int = 640,
    pitches_deg: tuple[float, ...] = (0.0,),
    pano_hw: tuple[int, int] = (320, 640),
    radius_m: float = 50.0,
    progress: bool = True,
    on_point: Callable[[int], None] | None = None,
) -> dict:
    """Fetch and assemble the panoramas of a route; returns the ``route.json`` document."""
    route_dir = Path(route_dir)
    headings = [360.0 * k / n_headings for k in range(n_headings)]
    poses = [(h, float(p)) for p in pitches_deg for h in headings]
    points = []
    for k, (lat, lon) in enumerate(
        tqdm(
            np.asarray(points_latlon),
            desc=f"route {route_dir.name}",
            unit="pano",
            disable=not progress,
        )
    ):
        meta = _point_metadata(client, route_dir, k, lat, lon, radius_m)
        points.append(_route_point(k, lat, lon, meta, frame))
        if meta["status"] == "OK":
            _panorama(client, route_dir, k, meta, poses, view_px, fov_deg, pano_hw)
        if on_point is not None:
            on_point(k)
    doc = {
        "format": ROUTE_FORMAT,
        "version": 1,
        "name": route_dir.name,
        "frame": {"lat0_deg": frame.lat0_deg, "lon0_deg": frame.lon0_deg},
        "headings_deg": headings,
        "pitches_deg": [float(p) for p in pitches_deg],
        "fov_deg": fov_deg,
        "view_px": view_px,
        "pano_hw": list(pano_hw),
        "points": points,
        "license": LICENSE_NOTE,
        "provenance": {
            "api": "Google Street View Static API",
            "endpoint": client.base_url + STREETVIEW_PATH,
        },
    }
    write_json(route_dir / "route.json", doc)
    return doc


def _route_point(k: int, lat: float, lon: float, meta: dict, frame: LocalFrame) -> dict:
    """Route point ``k`` in ``route.json``: the requested lat/lon and the metadata's status; with
    a panorama (status OK), its id, date, snapped lat/lon, map metres and file."""
    point = {"k": k, "requested_latlon": [float(lat), float(lon)], "status": meta["status"]}
    if meta["status"] == "OK":
        plat, plon = float(meta["location"]["lat"]), float(meta["location"]["lng"])
        point.update(
            pano_id=meta.get("pano_id"),
            date=meta.get("date"),
            pano_latlon=[plat, plon],
            xy=frame.xy_of_latlon(np.array([plat, plon])).tolist(),
            pano=f"pano/{k}.png",
        )
    return point


def _point_metadata(
    client: ApiClient, route_dir: Path, k: int, lat: float, lon: float, radius_m: float
) -> dict:
    """The metadata answer of route point ``k`` (the nearest panorama within ``radius_m``), from
    ``meta/<k>.json`` or requested (free) and cached there; a rejected key or an unexpected
    status is an error."""
    meta_path = route_dir / "meta" / f"{k}.json"
    if meta_path.is_file():
        return json.loads(meta_path.read_text())
    _, meta = client.get(
        STREETVIEW_METADATA_PATH,
        {
            "location": f"{lat:.7f},{lon:.7f}",
            "radius": str(int(radius_m)),
            "source": "outdoor",
        },
        _metadata_json,
        f"route point {k} metadata",
    )
    if meta["status"] == "REQUEST_DENIED":
        raise InvalidKeyError(
            f"route point {k} metadata: the API rejected the key (REQUEST_DENIED); "
            "check the key and that the Street View Static API is enabled for it"
        )
    if meta["status"] not in ("OK", "ZERO_RESULTS", "NOT_FOUND"):
        raise FetchError(f"route point {k} metadata: status {meta['status']}")
    meta.pop("error_message", None)
    write_json(meta_path, meta)
    return meta


def _panorama(
    client: ApiClient,
    route_dir: Path,
    k: int,
    meta: dict,
    poses: list[tuple[float, float]],
    view_px: int,
    fov_deg: float,
    pano_hw: tuple[int, int],
) -> None:
    """``pano/<k>.png``, unless it is cached: the views at ``poses`` (heading, pitch) fetched (or
    read from their cache) and assembled into one equirectangular panorama."""
    pano_path = route_dir / "pano" / f"{k}.png"
    if cached_ok(pano_path, (pano_hw[1], pano_hw[0])):
        return
    views = [_view(client, route_dir, k, h, p, meta, view_px, fov_deg) for h, p in poses]
    pano, _ = assemble_panorama(
        views, [h for h, _ in poses], fov_deg, pano_hw, [p for _, p in poses]
    )
    buf = io.BytesIO()
    Image.fromarray(pano).save(buf, format="PNG")
    write_bytes(pano_path, buf.getvalue())


def _view(
    client: ApiClient,
    route_dir: Path,
    k: int,
    heading: float,
    pitch: float,
    meta: dict,
    view_px: int,
    fov_deg: float,
) -> np.ndarray:
    stem = f"{k}_{heading:g}" + (f"_p{pitch:g}" if pitch else "")
    for ext in (".jpg", ".png"):
        p = route_dir / "views" / f"{stem}{ext}"
        if cached_ok(p, (view_px, view_px)):
            return np.asarray(Image.open(p).convert("RGB"))
    params = {
        "size": f"{view_px}x{view_px}",
        "heading": f"{heading:g}",
        "fov": f"{fov_deg:g}",
        "pitch": f"{pitch:g}",
    }
    params.update(
        {"pano": meta["pano_id"]}
        if meta.get("pano_id")
        else {"location": f"{meta['location']['lat']},{meta['location']['lng']}"}
    )
    body, im = client.get(
        STREETVIEW_PATH,
        params,
        lambda b: decode_image(b, (view_px, view_px)),
        f"route point {k} view at heading {heading:g}, pitch {pitch:g}",
    )
    ext = ".jpg" if im.format == "JPEG" else ".png"
    if im.format not in ("JPEG", "PNG"):
        buf = io.BytesIO()
        im.save(buf, format="PNG")
        body = buf.getvalue()
    write_bytes(route_dir / "views" / f"{stem}{ext}", body)
    return np.asarray(im.convert("RGB"))
