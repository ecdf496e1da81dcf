"""``wag world info PRESET``, ``wag world gallery PRESET -o FILE.png`` and
``wag world export-drive ROUTE DIR``."""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from wag.cli import add_quiet_option
from wag.config import add_set_option
from wag.errors import UserError, check_writable_file, is_user_error
from wag.world.config import PRESETS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("world")
    wsub = p.add_subparsers(dest="world_command", metavar="WORLD_COMMAND")
    for name, helptext in (
        ("info", "print the facts of a world preset (extent, districts, captures, routes, splits)"),
        ("gallery", "render the overview, a district and eight aerial/panorama pairs to a PNG"),
    ):
        q = wsub.add_parser(name, help=helptext)
        q.add_argument("preset", choices=list(PRESETS))
        q.add_argument("--seed", type=int, default=0)
        q.add_argument(
            "--difficulty",
            type=float,
            default=None,
            help="capture difference scale (0 = identical)",
        )
        add_set_option(q, "config override, e.g. capture.noise_std=3 (repeatable)")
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
    q = wsub.add_parser(
        "export-drive",
        help="write a route as a recorded drive (panoramas + drive.csv) for `wag localize`",
        description="Write a synthetic route as a recorded drive: its panoramas (PNG), "
        "drive.csv (image,dx_m,dy_m[,heading_deg],lat,lon,true_x_m,true_y_m: the odometry as "
        "`wag run` draws it for --seed, the truth) and drive.json (the experiment, the seed, "
        "its initial distribution), so that `wag localize DIR` reproduces `wag run`. "
        "--format mcap (or sqlite3) writes it as a ROS 2 bag instead: PNG CompressedImages, "
        "nav_msgs/Odometry at 10 times the image rate with seeded jitter, drops and a late "
        "message and a cumulative covariance, the truth on /ground_truth and drive.json on "
        "/wag/drive (wag.localizer.bag_export).",
    )
    q.add_argument("route", help="route name: C-1 | C-2 | C-3 (chicago), singapore")
    q.add_argument("folder", help="the drive's folder (new, or without a drive.csv)")
    q.add_argument(
        "--world",
        default=None,
        choices=list(PRESETS),
        help="the route's world (default: the one world an experiment drives ROUTE in)",
    )
    q.add_argument("--seed", type=int, default=0, help="the experiment's seed (odometry noise)")
    q.add_argument("--world-seed", type=int, default=0, help="world seed (default 0)")
    q.add_argument("--steps", type=int, default=None, help="only the first STEPS route points")
    q.add_argument(
        "--size",
        default=None,
        metavar="HxW",
        help="panorama size, e.g. 64x256 (default: the checkpoint's input size)",
    )
    q.add_argument("--checkpoint", default="trinomial", help="whose input size (default trinomial)")
    q.add_argument(
        "--heading",
        default="north",
        choices=["north", "random"],
        help="north-aligned panoramas, or each rolled to a random heading written in "
        "heading_deg (default north)",
    )
    q.add_argument(
        "--camera",
        default=None,
        metavar="NAME",
        help="a pinhole camera (fov90, fov72): the route's camera experiment's views facing the "
        "direction of travel, body-frame odometry (forward_m,left_m,dyaw_deg) and "
        "true_heading_deg instead of panoramas (--size: the view's HxW, default 32x32)",
    )
    q.add_argument(
        "--format",
        default="folder",
        choices=["folder", "mcap", "sqlite3"],
        help="a drive folder (default), or a ROS 2 bag folder in MCAP or sqlite3 storage",
    )
    add_quiet_option(q, help="no progress bar")
    q.set_defaults(func=cmd_export_drive)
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


def _size(text: str | None, pinhole: bool = False) -> tuple[int, int] | None:
    """``"64x256"`` -> ``(64, 256)``; a bad one is a :class:`UserError` (a ``pinhole`` view:
    any ``H, W >= 2``)."""
    if text is None:
        return None
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UserError(f"--size {text!r}: write it as HxW, e.g. 64x256") from None
    if pinhole:
        if h < 2 or w < 2:
            raise UserError(f"--size {text!r}: a camera view needs H, W >= 2, e.g. 32x32")
        return h, w
    if h < 2 or h % 2 or w < 4:
        raise UserError(f"--size {text!r}: H must be even and >= 2, W >= 4, e.g. 64x256")
    return h, w


def cmd_export_drive(args) -> int:
    from pathlib import Path

    from wag.errors import check_data_root, check_writable_dir

    size = _size(args.size, args.camera is not None)
    if args.camera is not None and args.heading != "north":
        raise UserError("--heading rolls panoramas; a --camera drive faces the direction of travel")
    if args.seed < 0 or args.world_seed < 0:
        raise UserError("--seed and --world-seed must be >= 0")
    if args.steps is not None and args.steps < 2:
        raise UserError(f"--steps {args.steps}: a drive needs at least 2 steps")
    folder = check_writable_dir(args.folder, "folder")
    if (Path(folder) / "drive.csv").exists():
        raise UserError(f"{folder} already holds a drive (drive.csv); choose another folder")
    bag = args.format != "folder"
    if bag and Path(folder).exists() and (not Path(folder).is_dir() or any(folder.iterdir())):
        raise UserError(f"{folder} already exists; choose a new folder for the bag")
    check_data_root()  # the rendered panoramas are cached there
    from wag.experiments.drives import experiment_of, world_of

    world = args.world or world_of(args.route)
    experiment = experiment_of(world, args.route, args.camera)  # a route no experiment drives
    t = time.perf_counter()
    if bag:
        return _export_bag(args, Path(folder), world, experiment, size, t)
    drive = _export_folder(args, folder, world, size)
    print(
        f"wrote {len(drive)} {'panoramas' if args.camera is None else args.camera + ' views'} "
        f"and drive.csv to {folder} in "
        f"{time.perf_counter() - t:.1f} s ({drive.meta['experiment']}, seed {args.seed}); "
        f"localise it with: wag localize {folder} --tiles TILES.npz (from `wag embed "
        f"{world} {args.checkpoint} --out TILES.npz`)"
    )
    return 0


def _export_folder(args, folder, world: str, size) -> Any:
    """The route's drive folder (:func:`wag.experiments.drives.export_route_drive`) as the
    command's options ask, at ``folder``."""
    from wag.experiments.drives import export_route_drive

    return export_route_drive(
        folder,
        args.route,
        world=world,
        seed=args.seed,
        world_seed=args.world_seed,
        steps=args.steps,
        size=size,
        checkpoint=args.checkpoint,
        heading=args.heading,
        progress=not args.quiet,
        camera=args.camera,
    )


def _export_bag(args, folder, world: str, experiment: str, size, t0: float) -> int:
    """``export-drive --format mcap|sqlite3``: the folder drive exported beside ``folder`` (the
    same code path as ``--format folder``), then converted into the bag ``folder``
    (:func:`wag.localizer.bag_export.drive_to_bag`) and removed."""
    import shutil
    import tempfile
    from pathlib import Path

    from wag.localizer.bag_export import drive_to_bag
    from wag.system.seeding import scenario_rng

    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.drive-", dir=folder.parent))
    try:
        drive = _export_folder(args, tmp / "drive", world, size)
        drive_to_bag(drive, folder, scenario_rng(experiment, args.seed, "bag"), storage=args.format)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    what = "panoramas" if args.camera is None else args.camera + " views"
    print(
        f"wrote {len(drive)} {what} as a ROS 2 bag ({args.format}) to {folder} in "
        f"{time.perf_counter() - t0:.1f} s ({experiment}, seed {args.seed}); list it with: wag "
        f"localize --list {folder}; localise it with: wag localize {folder} --tiles TILES.npz"
    )
    return 0
