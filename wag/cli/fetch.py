"""``wag data fetch-tiles`` and ``wag data fetch-panoramas`` (registered by :mod:`wag.cli.data`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from wag.cli import add_quiet_option
from wag.data.fetch import DEFAULT_BASE_URL, ApiClient, FetchError, RetryPolicy, read_key
from wag.data.fetch_pano import fetch_route, read_route_file, resample_route
from wag.data.fetch_tiles import fetch_tiles, plan_area
from wag.data.manifest import data_root
from wag.geo import GRID_PRESETS, LocalFrame


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != n:
        raise argparse.ArgumentTypeError(
            f"{what} must be {n} comma-separated numbers; got {text!r}"
        )
    return vals


def _window(text: str) -> tuple[int, int, int, int]:
    try:
        rows, cols = text.split(",")
        (i0, i1), (j0, j1) = (tuple(int(v) for v in part.split(":")) for part in (rows, cols))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--window must look like I0:I1,J0:J1 (rows, columns); got {text!r}"
        ) from None
    return i0, i1, j0, j1


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--key-env",
        default=None,
        metavar="VAR",
        help="name of the environment variable holding the API key (the key itself is never "
        "written)",
    )
    p.add_argument("--out", default=None, help="area folder (default: $WAG_DATA/real/AREA)")
    p.add_argument(
        "--base-url", default=DEFAULT_BASE_URL, help="API host (tests point it at a local server)"
    )
    p.add_argument(
        "--rate", type=float, default=10.0, help="requests per second (token bucket, default 10)"
    )
    p.add_argument("--burst", type=int, default=1, help="token-bucket burst (default 1)")
    p.add_argument("--retries", type=int, default=8, help="attempts per request (default 8)")
    p.add_argument(
        "--backoff-s",
        type=float,
        default=1.0,
        help="first back-off in seconds, doubling (default 1)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the back-off jitter")
    add_quiet_option(p, "no_progress", "no progress bar")


def register(dsub: argparse._SubParsersAction) -> None:
    pt = dsub.add_parser(
        "fetch-tiles",
        help="fetch an area's satellite tiles from the Google Static Maps API (resumable)",
    )
    pt.add_argument("area", help=f"preset {sorted(GRID_PRESETS)} or a name for --bbox")
    pt.add_argument(
        "--bbox",
        type=lambda t: _floats(t, 4, "--bbox"),
        default=None,
        metavar="LAT_MIN,LON_MIN,LAT_MAX,LON_MAX",
        help="a bounding box instead of a preset",
    )
    pt.add_argument(
        "--tile-m", type=float, default=None, help="tile side in metres (with --bbox; e.g. 60)"
    )
    pt.add_argument(
        "--window",
        type=_window,
        default=None,
        metavar="I0:I1,J0:J1",
        help="fetch only these rows/columns",
    )
    pt.add_argument("--image-px", type=int, default=640, help="requested image size (default 640)")
    pt.add_argument(
        "--scale", type=int, default=1, choices=(1, 2), help="Static Maps scale (default 1)"
    )
    pt.add_argument(
        "--m-per-px",
        type=float,
        default=0.1,
        help="target resolution picking the zoom (default 0.1)",
    )
    pt.add_argument(
        "--dry-run",
        action="store_true",
        help="print the plan (zoom, crop, requests left) and stop; no key needed",
    )
    _common(pt)
    pt.set_defaults(func=cmd_fetch_tiles)

    pp = dsub.add_parser(
        "fetch-panoramas",
        help="fetch 360-degree panoramas along a route from the Street View Static API",
    )
    pp.add_argument(
        "area",
        help="area folder name under $WAG_DATA/real (its tiles.json frame is used when present)",
    )
    pp.add_argument("--route", required=True, help="CSV of lat,lon lines or a GeoJSON LineString")
    pp.add_argument("--name", default=None, help="route name (default: the route file's stem)")
    pp.add_argument(
        "--spacing-m",
        type=float,
        default=None,
        help="resample the route every N metres (default: as given)",
    )
    pp.add_argument("--headings", type=int, default=4, help="headings per panorama (default 4)")
    pp.add_argument(
        "--pitches",
        type=lambda t: tuple(float(v) for v in t.split(",")),
        default=(0.0,),
        metavar="P,...",
        help="pitches of the views in degrees (default 0; 0,60,-60 for nearly the whole sphere)",
    )
    pp.add_argument(
        "--fov", type=float, default=90.0, help="horizontal field of view of a view (default 90)"
    )
    pp.add_argument("--view-px", type=int, default=640, help="view size in pixels (default 640)")
    pp.add_argument(
        "--pano-hw",
        type=lambda t: tuple(int(v) for v in _floats(t, 2, "--pano-hw")),
        default=(320, 640),
        metavar="H,W",
        help="assembled panorama size (default 320,640)",
    )
    pp.add_argument(
        "--dry-run",
        action="store_true",
        help="print the plan (points, views, requests left) and stop; no key needed",
    )
    _common(pp)
    pp.set_defaults(func=cmd_fetch_panoramas)


def _client(args: argparse.Namespace) -> ApiClient:
    if not args.key_env:
        raise FetchError(
            "--key-env VAR is required: the name of the environment variable holding your API key"
        )
    return ApiClient(
        key=read_key(args.key_env),
        base_url=args.base_url,
        rate_per_s=args.rate,
        burst=args.burst,
        retry=RetryPolicy(max_attempts=args.retries, base_s=args.backoff_s),
        seed=args.seed,
    )


def _area_dir(args: argparse.Namespace) -> Path:
    return Path(args.out) if args.out else data_root() / "real" / args.area


def cmd_fetch_tiles(args: argparse.Namespace) -> int:
    plan = plan_area(
        args.area,
        bbox=args.bbox,
        tile_m=args.tile_m,
        window=args.window,
        image_px=args.image_px,
        scale=args.scale,
        target_m_per_px=args.m_per_px,
    )
    area_dir = _area_dir(args)
    todo = sum(1 for _ in plan.tiles())
    print(
        f"{plan.area}: {plan.grid.rows} x {plan.grid.cols} tiles of {plan.grid.tile_m:g} m, "
        f"zoom {plan.zoom}, "
        f"{todo} in the window; cache {area_dir}"
    )
    if args.dry_run:
        return _dry_run(plan, area_dir, args.rate)
    client = _client(args)
    rep = fetch_tiles(plan, area_dir, client, progress=not args.no_progress)
    print(
        f"{plan.area}: {rep.fetched} fetched, {rep.skipped} already cached, {rep.total} in all; "
        f"{_stats(client)}"
    )
    return 0


def _dry_run(plan, area_dir: Path, rate: float) -> int:
    from wag.data.fetch_tiles import cached_ok, tile_path

    i0, _, j0, _ = plan.rows_cols
    lat, _ = plan.center_latlon(i0, j0)
    left, top, right, bottom = plan.crop_box_px(i0)
    size = (plan.image_px * plan.scale,) * 2
    left_to_fetch = sum(not cached_ok(tile_path(area_dir, i, j), size) for i, j in plan.tiles())
    print(
        f"  {plan.image_px} px images at {plan.m_per_px(lat):.4f} m/px "
        f"({plan.image_px * plan.m_per_px(lat):.1f} m), "
        f"cropped to {right - left:.0f} x {bottom - top:.0f} px per {plan.grid.tile_m:g} m tile"
    )
    print(
        f"  {left_to_fetch} requests left (about {left_to_fetch / rate / 60:.1f} min at {rate:g}/s)"
    )
    return 0


def _stats(client: ApiClient) -> str:
    s = client.stats
    fails = ", ".join(
        f"{k} {v}" for k, v in sorted(s.items()) if k not in ("requests", "ok", "retries")
    )
    return f"{s.get('requests', 0)} requests, {s.get('retries', 0)} retries" + (
        f" ({fails})" if fails else ""
    )


def _check_view_args(args: argparse.Namespace) -> None:
    """The view settings of ``fetch-panoramas``, before any request."""
    if args.headings < 1:
        raise FetchError(f"--headings {args.headings}: must be at least 1")
    if not 0 < args.fov < 180:
        raise FetchError(f"--fov {args.fov:g}: must be in (0, 180) degrees")
    if not 1 <= args.view_px <= 640:
        raise FetchError(f"--view-px {args.view_px}: the API serves 1..640 pixels")
    if any(not -90 <= p <= 90 for p in args.pitches):
        raise FetchError(f"--pitches {args.pitches}: each must be in [-90, 90] degrees")
    if args.spacing_m is not None and not args.spacing_m > 0:
        raise FetchError(f"--spacing-m {args.spacing_m:g}: must be a positive number of metres")
    if min(args.pano_hw) < 2:
        raise FetchError(f"--pano-hw {args.pano_hw}: both sizes must be at least 2 pixels")


def _route_dry_run(pts, route_dir: Path, args: argparse.Namespace) -> int:
    """What ``fetch-panoramas`` would request: the free metadata calls not cached yet and, at
    most, the views of every panorama not assembled yet (a point without imagery needs none)."""
    from wag.data.fetch_tiles import cached_ok

    views_per_pano = args.headings * len(args.pitches)
    meta_left = sum(not (route_dir / "meta" / f"{k}.json").is_file() for k in range(len(pts)))
    size = (args.pano_hw[1], args.pano_hw[0])
    panos_left = sum(not cached_ok(route_dir / "pano" / f"{k}.png", size) for k in range(len(pts)))
    lat, lon = pts[0]
    print(
        f"  {views_per_pano} views per panorama ({args.headings} headings x pitches "
        f"{','.join(f'{p:g}' for p in args.pitches)}), {args.view_px} px, fov {args.fov:g}; "
        f"first point {lat:.6f},{lon:.6f}"
    )
    left = meta_left + panos_left * views_per_pano
    print(
        f"  {meta_left} metadata requests (free) and at most {panos_left * views_per_pano} view "
        f"requests left (about {left / args.rate / 60:.1f} min at {args.rate:g}/s)"
    )
    return 0


def cmd_fetch_panoramas(args: argparse.Namespace) -> int:
    _check_view_args(args)
    area_dir = _area_dir(args)
    latlon = read_route_file(args.route)
    if len(latlon) == 0:
        raise FetchError(f"route file {args.route} holds no point; lines are 'lat,lon'")
    meta = area_dir / "tiles.json"
    if meta.is_file():
        f = json.loads(meta.read_text())["frame"]
        frame = LocalFrame(f["lat0_deg"], f["lon0_deg"])
    elif args.area in GRID_PRESETS:
        frame = GRID_PRESETS[args.area].frame
    else:
        frame = LocalFrame(float(latlon[0, 0]), float(latlon[0, 1]))
    pts = resample_route(latlon, frame, args.spacing_m)
    name = args.name or Path(args.route).stem
    print(
        f"route {name}: {len(pts)} points"
        + (f" every {args.spacing_m:g} m" if args.spacing_m else "")
        + f"; cache {area_dir / 'routes' / name}"
    )
    if args.dry_run:
        return _route_dry_run(pts, area_dir / "routes" / name, args)
    client = _client(args)
    doc = fetch_route(
        pts,
        area_dir / "routes" / name,
        client,
        frame,
        n_headings=args.headings,
        pitches_deg=args.pitches,
        fov_deg=args.fov,
        view_px=args.view_px,
        pano_hw=args.pano_hw,
        progress=not args.no_progress,
    )
    ok = sum(p["status"] == "OK" for p in doc["points"])
    print(
        f"route {name}: {ok} panoramas of {len(doc['points'])} points; "
        f"{area_dir / 'routes' / name}; {_stats(client)}"
    )
    return 0
