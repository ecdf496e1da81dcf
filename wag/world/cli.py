"""``wag world info PRESET`` and ``wag world gallery PRESET -o FILE.png``."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from wag.errors import UserError, check_writable_file, is_user_error


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("world")
    wsub = p.add_subparsers(dest="world_command", metavar="WORLD_COMMAND")
    for name, helptext in (
        ("info", "print the facts of a world preset (extent, districts, captures, routes, splits)"),
        ("gallery", "render the overview, a district and eight aerial/panorama pairs to a PNG"),
    ):
        q = wsub.add_parser(name, help=helptext)
        q.add_argument("preset", choices=["chicago", "singapore"])
        q.add_argument("--seed", type=int, default=0)
        q.add_argument(
            "--difficulty",
            type=float,
            default=None,
            help="capture difference scale (0 = identical)",
        )
        q.add_argument(
            "--set",
            dest="overrides",
            action="append",
            metavar="KEY=VALUE",
            help="config override, e.g. capture.noise_std=3 (repeatable)",
        )
        if name == "info":
            q.add_argument("--json", action="store_true", help="print JSON")
            q.add_argument(
                "--no-routes", action="store_true", help="skip driving the route presets"
            )
            q.set_defaults(func=cmd_info)
        else:
            q.add_argument("-o", "--output", required=True, help="PNG file to write")
            q.add_argument("--map-px", type=int, default=1024, help="overview size in pixels")
            q.add_argument(
                "--workers", type=int, default=2, help="processes rendering the overview"
            )
            q.set_defaults(func=cmd_gallery)
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])


def _world(args):
    from wag.config import parse_overrides
    from wag.world import load_world

    if args.seed < 0:
        raise UserError(f"--seed {args.seed}: a world seed must be >= 0")
    try:
        return load_world(
            args.preset,
            seed=args.seed,
            difficulty=args.difficulty,
            overrides=parse_overrides(args.overrides),
        )
    except ValueError as exc:
        if is_user_error(exc):
            raise
        raise UserError(f"world {args.preset}: {exc}") from None


def world_info(world, routes: bool = True) -> dict:
    """The facts ``wag world info`` prints, as a dict."""
    from dataclasses import asdict

    from wag.world.vocab import DISTRICT_NAMES

    g = world.grid
    p = world.plan
    nu = int(np.ceil(g.cols * g.tile_m / p.du))
    nv = int(np.ceil(g.rows * g.tile_m / p.dv))
    types = [p.district_type(a, b) for a in range(nu) for b in range(nv)]
    counts = {DISTRICT_NAMES[t]: int(c) for t, c in zip(*np.unique(types, return_counts=True))}
    info = {
        "preset": world.preset,
        "seed": world.seed,
        "version": world.version,
        "difficulty": world.difficulty,
        "grid": {**g.to_dict(), "bounds_m": list(g.bounds), "area_km2": round(g.area_km2, 2)},
        "frame": {"lat0_deg": world.frame.lat0_deg, "lon0_deg": world.frame.lon0_deg},
        "base_resolution_m_per_px": world.res,
        "chunk_tiles": world.chunk_tiles,
        "districts": counts,
        "captures": {k: asdict(world.capture(k)) for k in ["aerial", *range(world.n_ground)]},
        "splits": {k: [list(b) for b in v] for k, v in world.split_regions.items()},
        "split_tiles": {
            k: int(len(world.tile_indices_of_split(k))) for k in ("train", "val", "test")
        },
    }
    if routes:
        info["routes"] = {}
        for name in world.config["routes"]["presets"]:
            r = world.route(name)
            info["routes"][name] = {
                "steps": r.steps,
                "length_m": round(r.length_m, 1),
                "spacing_m": round(r.spacing_m, 2),
                "start_xy": [round(float(v), 1) for v in r.xy[0]],
            }
    return info


def cmd_info(args) -> int:
    info = world_info(_world(args), routes=not args.no_routes)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    for k, v in info.items():
        if isinstance(v, dict):
            print(f"{k}:")
            for kk, vv in v.items():
                print(f"  {kk}: {vv}")
        else:
            print(f"{k}: {v}")
    return 0


def cmd_gallery(args) -> int:
    from wag.world.gallery import save_gallery

    if args.map_px < 64:
        raise UserError(f"--map-px {args.map_px}: must be at least 64 pixels")
    if args.workers < 1:
        raise UserError(f"--workers {args.workers}: must be at least 1")
    check_writable_file(args.output, "-o")  # before minutes of rendering
    t = time.perf_counter()
    out = save_gallery(
        _world(args), args.output, map_px=args.map_px, workers=args.workers, seed=args.seed
    )
    print(f"wrote {out} in {time.perf_counter() - t:.1f} s")
    return 0
