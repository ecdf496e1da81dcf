"""360-degree north-aligned panoramas along a route, from the Street View Static API.

For each route point the free metadata endpoint gives the nearest panorama (id, snapped
location, date); ``n_headings`` perspective views of that panorama (headings ``360 k / n``
degrees clockwise from north, pitch 0, horizontal field of view ``fov_deg``) are fetched and
re-projected into one equirectangular panorama by :func:`assemble_panorama`.

Cache (``route_dir`` is ``<data root>/real/<area>/routes/<route>``)::

    route_dir/meta/<k>.json          the metadata answer of point k (no key)
    route_dir/views/<k>_<h>.<ext>    view of point k at heading h degrees, as served
    route_dir/pano/<k>.png           the assembled panorama
    route_dir/route.json             points (requested and snapped lat/lon, xy, pano id, date), settings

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

from wag.data.fetch import STREETVIEW_METADATA_PATH, STREETVIEW_PATH, ApiClient, FetchError, InvalidKeyError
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


def assemble_panorama(views: list[np.ndarray], headings_deg: list[float], fov_deg: float,
                      out_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Re-project pinhole views (pitch 0) into a north-aligned equirectangular panorama.

    Args:
        views: ``n`` arrays ``(Hv, Wv, 3)`` uint8, view ``k`` looking at ``headings_deg[k]``.
        headings_deg: degrees clockwise from north.
        fov_deg: horizontal field of view of each view (focal ``f = (Wv/2) / tan(fov/2)`` px).
        out_hw: ``(H, W)`` of the panorama.

    Returns:
        ``(pano, covered)``: ``(H, W, 3)`` uint8 (0 where no view sees) and ``(H, W)`` bool.
        Each pixel is sampled bilinearly from the view whose heading is nearest its azimuth.
    """
    az, el = pano_directions(out_hw)
    heads = np.radians(np.asarray(headings_deg, dtype=np.float64))
    delta_all = np.angle(np.exp(1j * (az[None] - heads[:, None, None])))  # wrapped to (-pi, pi]
    best = np.argmin(np.abs(delta_all), axis=0)
    delta = np.take_along_axis(delta_all, best[None], axis=0)[0]
    pano = np.zeros((*out_hw, 3), dtype=np.float64)
    covered = np.zeros(out_hw, dtype=bool)
    for k, view in enumerate(views):
        hv, wv = view.shape[:2]
        f = (wv / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
        sel = best == k
        fwd = np.cos(el[sel]) * np.cos(delta[sel])
        right = np.cos(el[sel]) * np.sin(delta[sel])
        up = np.sin(el[sel])
        ok = fwd > 1e-9
        u = np.where(ok, wv / 2.0 + f * right / np.where(ok, fwd, 1), -1)  # pixel-edge coordinates
        v = np.where(ok, hv / 2.0 - f * up / np.where(ok, fwd, 1), -1)
        ok &= (u >= 0) & (u <= wv) & (v >= 0) & (v <= hv)
        vals = _bilinear(view.astype(np.float64), v[ok] - 0.5, u[ok] - 0.5)
        idx = np.flatnonzero(sel)[ok]
        pano.reshape(-1, 3)[idx] = vals
        covered.reshape(-1)[idx] = True
    return np.clip(np.rint(pano), 0, 255).astype(np.uint8), covered


def _bilinear(img: np.ndarray, r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Sample ``(H, W, C)`` at continuous pixel-centre coordinates (clamped at the border)."""
    h, w = img.shape[:2]
    r = np.clip(r, 0, h - 1)
    c = np.clip(c, 0, w - 1)
    r0 = np.minimum(np.floor(r).astype(np.int64), h - 2) if h > 1 else np.zeros(len(r), np.int64)
    c0 = np.minimum(np.floor(c).astype(np.int64), w - 2) if w > 1 else np.zeros(len(c), np.int64)
    fr, fc = (r - r0)[:, None], (c - c0)[:, None]
    r1, c1 = np.minimum(r0 + 1, h - 1), np.minimum(c0 + 1, w - 1)
    return ((1 - fr) * ((1 - fc) * img[r0, c0] + fc * img[r0, c1]) + fr * ((1 - fc) * img[r1, c0] + fc * img[r1, c1]))


def resample_route(latlon: np.ndarray, frame: LocalFrame, spacing_m: float | None) -> np.ndarray:
    """Points every ``spacing_m`` metres along the polyline ``(N, 2)`` lat/lon (``None``: as given)."""
    latlon = np.asarray(latlon, dtype=np.float64)
    if latlon.ndim != 2 or latlon.shape[1] != 2 or len(latlon) < 1:
        raise FetchError(f"a route needs (N, 2) lat/lon points; got shape {latlon.shape}")
    if spacing_m is None or len(latlon) < 2:
        return latlon
    xy = frame.xy_of_latlon(latlon)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    t = np.arange(0.0, s[-1] + 1e-3, spacing_m)  # 1 mm slack: an end point exactly on the spacing counts
    out = np.stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])], axis=1)
    return frame.latlon_of_xy(out)


def read_route_file(path: str | Path) -> np.ndarray:
    """``(N, 2)`` lat/lon from a CSV of ``lat,lon`` lines (header optional) or a GeoJSON LineString."""
    path = Path(path)
    if not path.is_file():
        raise FetchError(f"route file {path} does not exist")
    if path.suffix.lower() in (".json", ".geojson"):
        doc = json.loads(path.read_text())
        geom = doc.get("geometry", doc) if doc.get("type") == "Feature" else doc
        if geom.get("type") != "LineString":
            raise FetchError(f"{path}: expected a GeoJSON LineString (or a Feature holding one)")
        return np.array([[lat, lon] for lon, lat, *_ in geom["coordinates"]], dtype=np.float64)
    rows = []
    with open(path, newline="") as fh:
        for n, row in enumerate(csv.reader(fh), start=1):
            if not row or row[0].strip().startswith("#"):
                continue
            try:
                rows.append([float(row[0]), float(row[1])])
            except (ValueError, IndexError):
                if rows or n > 1:
                    raise FetchError(f"{path}:{n}: expected 'lat,lon'; got {row}") from None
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


def fetch_route(points_latlon: np.ndarray, route_dir: str | Path, client: ApiClient, frame: LocalFrame,
                n_headings: int = 4, fov_deg: float = 90.0, view_px: int = 640,
                pano_hw: tuple[int, int] = (320, 640), radius_m: float = 50.0, progress: bool = True,
                on_point: Callable[[int], None] | None = None) -> dict:
    """Fetch and assemble the panoramas of a route; returns the ``route.json`` document."""
    route_dir = Path(route_dir)
    headings = [360.0 * k / n_headings for k in range(n_headings)]
    points = []
    for k, (lat, lon) in enumerate(tqdm(np.asarray(points_latlon), desc=f"route {route_dir.name}",
                                        unit="pano", disable=not progress)):
        meta_path = route_dir / "meta" / f"{k}.json"
        if meta_path.is_file():
            meta = json.loads(meta_path.read_text())
        else:
            _, meta = client.get(STREETVIEW_METADATA_PATH, {"location": f"{lat:.7f},{lon:.7f}",
                                                            "radius": str(int(radius_m)), "source": "outdoor"},
                                 _metadata_json, f"route point {k} metadata")
            if meta["status"] == "REQUEST_DENIED":
                raise InvalidKeyError(f"route point {k} metadata: the API rejected the key (REQUEST_DENIED); "
                                      "check the key and that the Street View Static API is enabled for it")
            if meta["status"] not in ("OK", "ZERO_RESULTS", "NOT_FOUND"):
                raise FetchError(f"route point {k} metadata: status {meta['status']}")
            meta.pop("error_message", None)
            write_json(meta_path, meta)
        point = {"k": k, "requested_latlon": [float(lat), float(lon)], "status": meta["status"]}
        if meta["status"] == "OK":
            plat, plon = float(meta["location"]["lat"]), float(meta["location"]["lng"])
            point.update(pano_id=meta.get("pano_id"), date=meta.get("date"), pano_latlon=[plat, plon],
                         xy=frame.xy_of_latlon(np.array([plat, plon])).tolist(), pano=f"pano/{k}.png")
            pano_path = route_dir / "pano" / f"{k}.png"
            if not cached_ok(pano_path, (pano_hw[1], pano_hw[0])):
                views = [_view(client, route_dir, k, h, meta, view_px, fov_deg) for h in headings]
                pano, _ = assemble_panorama(views, headings, fov_deg, pano_hw)
                buf = io.BytesIO()
                Image.fromarray(pano).save(buf, format="PNG")
                write_bytes(pano_path, buf.getvalue())
        points.append(point)
        if on_point is not None:
            on_point(k)
    doc = {"format": ROUTE_FORMAT, "version": 1, "name": route_dir.name,
           "frame": {"lat0_deg": frame.lat0_deg, "lon0_deg": frame.lon0_deg},
           "headings_deg": headings, "fov_deg": fov_deg, "view_px": view_px, "pano_hw": list(pano_hw),
           "points": points, "license": LICENSE_NOTE,
           "provenance": {"api": "Google Street View Static API", "endpoint": client.base_url + STREETVIEW_PATH}}
    write_json(route_dir / "route.json", doc)
    return doc


def _view(client: ApiClient, route_dir: Path, k: int, heading: float, meta: dict, view_px: int,
          fov_deg: float) -> np.ndarray:
    stem = f"{k}_{heading:g}"
    for ext in (".jpg", ".png"):
        p = route_dir / "views" / f"{stem}{ext}"
        if cached_ok(p, (view_px, view_px)):
            return np.asarray(Image.open(p).convert("RGB"))
    params = {"size": f"{view_px}x{view_px}", "heading": f"{heading:g}", "fov": f"{fov_deg:g}", "pitch": "0"}
    params.update({"pano": meta["pano_id"]} if meta.get("pano_id") else
                  {"location": f"{meta['location']['lat']},{meta['location']['lng']}"})
    body, im = client.get(STREETVIEW_PATH, params, lambda b: decode_image(b, (view_px, view_px)),
                          f"route point {k} view at heading {heading:g}")
    ext = ".jpg" if im.format == "JPEG" else ".png"
    if im.format not in ("JPEG", "PNG"):
        buf = io.BytesIO()
        im.save(buf, format="PNG")
        body = buf.getvalue()
    write_bytes(route_dir / "views" / f"{stem}{ext}", body)
    return np.asarray(im.convert("RGB"))
