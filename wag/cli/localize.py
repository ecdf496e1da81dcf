"""``wag localize DRIVE --tiles TILES.npz``: a recorded drive (a folder, or a ROS 2 bag:
:mod:`wag.localizer.bag`) through the online localiser; ``wag localize --list BAG``: a bag's
topics."""

from __future__ import annotations

import argparse
import contextlib
import math
import socket
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from wag.cli import add_quiet_option
from wag.config import add_set_option, parse_overrides
from wag.errors import UserError, check_writable_dir
from wag.localizer.drive import MAX_STEP_M

#: The port a spawned viewer listens on (Rerun's default).
VIEWER_PORT = 9876
#: Seconds a spawned viewer gets to start listening.
SPAWN_WAIT_S = 20.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "localize",
        description="Localise a recorded drive (a folder of panoramas and drive.csv: columns "
        "image,dx_m,dy_m[,heading_deg][,lat,lon], or image,x_m,y_m,... with cumulative "
        "odometry) against a tile database made by `wag embed WORLD CKPT --out TILES.npz`. "
        "A camera drive (`wag world export-drive ROUTE DIR --camera fov90`: pinhole images, "
        "body-frame odometry forward_m,left_m,dyaw_deg, the camera in drive.json) needs a pose "
        "network's database (e.g. rewag-fov90) and also estimates the heading. "
        "Or a ROS 2 bag (a rosbag2 folder, or a .mcap or .db3 file): its images "
        "(sensor_msgs/CompressedImage or Image) and odometry (nav_msgs/Odometry), the odometry "
        "interpolated at each image's stamp. "
        "Writes the per-step table, the summary and a Rerun recording as `wag run` does, and an "
        "MCAP of the estimates (poses, fixes, diagnostics) for Foxglove and `ros2 bag play`, and "
        "prints progress (and the error when the drive has its truth).",
    )
    p.add_argument(
        "drive", type=Path, help="the drive's folder, or a ROS 2 bag (folder, .mcap or .db3)"
    )
    p.add_argument("--tiles", type=Path, default=None, help="tile database (.npz)")
    p.add_argument(
        "--list",
        action="store_true",
        help="list the bag's topics (types, message counts, rates from the stamps) and exit",
    )
    p.add_argument(
        "--image-topic",
        default=None,
        help="a bag's image topic (default: the bag's only sensor_msgs/CompressedImage or "
        "Image topic)",
    )
    p.add_argument(
        "--odom-topic",
        default=None,
        help="a bag's odometry topic (default: its only nav_msgs/Odometry topic); for a "
        "panorama network its frame must be ENU-aligned (x east, y north)",
    )
    p.add_argument(
        "--truth-topic",
        default=None,
        help="a bag's ground truth (nav_msgs/Odometry in metres of the tile database's frame), "
        "for the error metrics (optional)",
    )
    p.add_argument(
        "--max-gap-s",
        type=float,
        default=None,
        metavar="SECONDS",
        help="an odometry gap longer than this around an image step is reported and widens the "
        "step's motion noise by gap / max-gap-s (default 1.0)",
    )
    p.add_argument(
        "--pano-heading",
        default=None,
        help="where column 0 of a bag's panoramas faces: north (default) or odom[:DEG] (the "
        "odometry's heading plus DEG degrees clockwise)",
    )
    p.add_argument("--no-mcap", dest="mcap", action="store_false", help="no MCAP of the estimates")
    p.add_argument(
        "--checkpoint",
        default=None,
        help="the network that made the tile database (default: the one it names)",
    )
    p.add_argument(
        "--system",
        default=None,
        help="wag | wag-recover | baseline | no-trinomial | wag-grid | baseline-grid | rewag | "
        "rewag-compass | fov-agnostic: the measurement model and filter (default: wag-recover, "
        "which notices it is lost and finds itself again, for a robot's own recording; the "
        "experiment's wag for a drive exported from one; rewag for a pose network's database)",
    )
    p.add_argument(
        "--seed", type=int, default=None, help="filter seed (default: the drive's, else 0)"
    )
    p.add_argument(
        "--prior",
        default=None,
        help="what is known of the start: uniform | gaussian:X,Y,SIGMA_M | "
        "gaussian-latlon:LAT,LON,SIGMA_M | exact:X,Y | exact-latlon:LAT,LON, and for a camera "
        "drive optionally +compass:DEG,SIGMA_DEG (the heading; default uniform over 360 "
        "degrees) (default: the drive's drive.json prior, else uniform)",
    )
    p.add_argument(
        "--preset",
        default=None,
        help="experiment whose filter settings and seeding to use (default: the drive's "
        "experiment, else chicago-c1, or chicago-c1-<camera> for a camera drive)",
    )
    add_set_option(p, "override a setting, e.g. --set n_particles=20000")
    p.add_argument("--steps", type=int, default=None, help="only the first STEPS panoramas")
    p.add_argument(
        "--max-step-m",
        type=float,
        default=MAX_STEP_M,
        metavar="METRES",
        help=f"the longest odometry step accepted (default {MAX_STEP_M:g} m; a longer one is a "
        "unit or export mistake)",
    )
    p.add_argument(
        "--batch",
        type=int,
        default=None,
        help="panoramas embedded at once (default 25, the experiments' chunks, which makes an "
        "exported drive give `wag run`'s numbers bit for bit); 1 embeds each at its step",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default runs/localize/<drive folder name>)",
    )
    p.add_argument("--no-rerun", dest="rerun", action="store_false", help="no Rerun recording")
    p.add_argument(
        "--live",
        action="store_true",
        help="stream each step to a Rerun viewer while the drive plays (spawns one; the .rrd "
        "is still written)",
    )
    p.add_argument(
        "--connect",
        default=None,
        metavar="URL",
        help="stream to the viewer at this gRPC URL instead of spawning one, e.g. "
        "rerun+http://127.0.0.1:9876/proxy (implies --live)",
    )
    p.add_argument(
        "--realtime",
        nargs="?",
        const="stamps",
        default=None,
        metavar="M_PER_S",
        help="play in real time: the images arrive at this speed, metres of odometry per second "
        "(e.g. 10), or without a number at a bag's stamps; a step slower than the images drops "
        "the frames it missed and takes the newest (the table's dropped column)",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads (default 1: a step's tensors are small, and on a busy 2-core "
        "machine two threads spin against each other; benchmarks/bench_localize.py)",
    )
    add_quiet_option(p, help="no progress bar")
    p.set_defaults(func=cmd_localize)


def live_url(args: argparse.Namespace) -> str | None:
    """The gRPC URL to stream to (``--connect``), or a spawned viewer's (``--live``); a viewer
    that does not answer is a :class:`UserError` before any work."""
    if args.connect:
        url = str(args.connect)
        if not url.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise UserError(
                f"--connect {url}: a Rerun gRPC URL starts with rerun+http://, e.g. "
                f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
            )
        if not listening(url, timeout_s=5.0):
            raise UserError(
                f"--connect {url}: no Rerun viewer answers there; start one (`rerun`, or "
                "`rerun --serve-web` on a machine without a display) or fix the address"
            )
        return url
    if not args.live:
        return None
    import rerun as rr

    url = f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
    rr.spawn(port=VIEWER_PORT, connect=False)
    if not listening(url, timeout_s=SPAWN_WAIT_S):
        raise UserError(
            f"--live: the spawned Rerun viewer is not listening on port {VIEWER_PORT} after "
            f"{SPAWN_WAIT_S:g} s (no display here?); run a viewer elsewhere and pass --connect URL"
        )
    return url


def listening(url: str, timeout_s: float) -> bool:
    """Whether something accepts TCP connections at the host and port of ``url``, polled for up
    to ``timeout_s`` seconds."""
    from urllib.parse import urlsplit

    parts = urlsplit(url)
    host = parts.hostname or "127.0.0.1"
    try:
        port = parts.port or (443 if parts.scheme.endswith("https") else VIEWER_PORT)
    except ValueError:
        return False
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection((host, port), timeout=1.0):
                return True
        except OSError:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.2)


def _warn(message: str) -> None:
    print(f"wag localize: warning: {message}", file=sys.stderr)


def _say(message: str) -> None:
    print(f"wag localize: {message}")


def realtime_of(text: str | None) -> tuple[float | None, bool]:
    """``--realtime``: ``(speed m/s or None, at the stamps)``; a bad one is a UserError."""
    if text is None:
        return None, False
    if text == "stamps":
        return None, True
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (v > 0 and math.isfinite(v)):
        raise UserError(
            f"--realtime {text}: give a speed > 0 in metres per second, or no number (a bag's "
            "stamps)"
        )
    return v, False


def cmd_localize(args: argparse.Namespace) -> int:
    from wag.localizer.bag import MAX_GAP_S, format_topics, is_bag, list_topics, load_bag
    from wag.localizer.drive import read_drive
    from wag.localizer.prior import Prior
    from wag.tiles.database import load_tile_database

    bag = is_bag(args.drive) or (args.drive.exists() and not args.drive.is_dir())
    bag = bag or args.drive.suffix.lower() in (".mcap", ".db3", ".bag")  # a missing one too
    if args.list:
        if not bag:
            raise UserError(
                f"--list {args.drive}: lists a ROS 2 bag's topics (a rosbag2 folder, or a .mcap "
                "or .db3 file); this is not one"
            )
        print(format_topics(args.drive, list_topics(args.drive)))
        return 0
    if args.tiles is None:
        raise UserError("--tiles TILES.npz is required (the tile database of `wag embed`)")
    if args.batch is not None and args.batch < 1:
        raise UserError(f"--batch {args.batch}: must be at least 1")
    speed, at_stamps = realtime_of(args.realtime)
    if args.steps is not None and args.steps < 2:
        raise UserError(f"--steps {args.steps}: a drive needs at least 2 steps")
    if args.threads < 1:
        raise UserError(f"--threads {args.threads}: must be at least 1")
    if args.seed is not None and args.seed < 0:
        raise UserError(f"--seed {args.seed}: a seed must be >= 0")
    if not (0 < args.max_step_m < float("inf")):
        raise UserError(f"--max-step-m {args.max_step_m:g}: give a number of metres > 0")
    max_gap = MAX_GAP_S if args.max_gap_s is None else args.max_gap_s
    if not (0 < max_gap < float("inf")):
        raise UserError(f"--max-gap-s {max_gap:g}: give a number of seconds > 0")
    bag_only = ("image_topic", "odom_topic", "truth_topic", "max_gap_s", "pano_heading")
    if not bag:
        given = [o for o in bag_only if getattr(args, o) is not None]
        if given:
            option = "--" + given[0].replace("_", "-")
            raise UserError(f"{option} is for a ROS 2 bag; {args.drive} is a drive folder")
        if at_stamps:
            raise UserError(
                f"--realtime without a speed plays a bag at its stamps; {args.drive} is a drive "
                "folder: give a speed in metres per second"
            )
        drive = read_drive(args.drive, args.max_step_m).truncated(args.steps)
    else:
        from wag.localizer.bag import parse_pano_heading

        parse_pano_heading(args.pano_heading)
        recording = load_bag(
            args.drive, args.image_topic, args.odom_topic, args.truth_topic, _warn, _say
        )
        recording.sync(max_gap, args.max_step_m, args.pano_heading)  # its errors: before the db
    prior = Prior.parse(args.prior) if args.prior else None
    db = load_tile_database(args.tiles)
    from wag.localizer.camera import camera_preset, pose_bins
    from wag.system.presets import EXPERIMENTS

    pose = pose_bins(db.meta.get("model_config")) is not None
    if bag:
        drive = recording.drive(pose, max_gap, args.max_step_m, args.pano_heading)
        drive = drive.truncated(args.steps)
    out = args.out if args.out is not None else Path("runs") / "localize" / drive.name
    check_writable_dir(out, "--out")
    meta = drive.meta
    from wag.localizer.run import check_drive_fits

    check_drive_fits(drive, pose)  # before the network is loaded
    named = meta.get("experiment") in EXPERIMENTS  # an export of one of the experiments
    # a robot's own recording gets the system that notices it is lost and finds itself again
    # (wag.filter.recovery) and weighs images metres apart as one view (temper_m); an exported
    # experiment's drive keeps the experiment's system, so that it gives `wag run`'s numbers
    args.system = args.system or ("rewag" if pose else "wag" if named else "wag-recover")
    preset = args.preset or (meta.get("experiment") if named else None)
    preset = preset or camera_preset(drive.camera, EXPERIMENTS)
    if prior is None:
        prior = Prior.from_init(meta["prior"]) if "prior" in meta else Prior.uniform()
    prior.check_on(db.grid, db.frame)  # on the map: before the network is loaded
    seed = args.seed if args.seed is not None else int(meta.get("seed", 0))
    checkpoint = args.checkpoint or db.meta["checkpoint"]["name"]
    args.realtime_m_s, args.realtime_stamps = speed, at_stamps
    with torch_threads(args.threads):
        return _localize(args, drive, db, out, preset, prior, seed, checkpoint)


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """torch's thread count set to ``n`` inside, restored after (``main()`` may run inside a
    larger process, e.g. the tests)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _localize(
    args: argparse.Namespace,
    drive: Any,
    db: Any,
    out: Path,
    preset: str,
    prior: Any,
    seed: int,
    checkpoint: str,
) -> int:
    """The checked drive through a :class:`wag.localizer.Localizer` on the tile database: the
    run's files under ``out``, one line of settings, then the result and the outputs."""
    from wag.localizer.localizer import Localizer
    from wag.localizer.run import drive_paths, run_drive
    from wag.tiles.cache import CHUNK

    paths = drive_paths(out, args.system, seed)
    url = live_url(args)
    sinks = _sinks(args.rerun, paths, url)
    stale = [] if args.rerun else [paths.pop("rrd")]  # an earlier run's, removed on success
    if not args.mcap:
        stale.append(paths.pop("mcap"))
    t0 = time.perf_counter()
    loc = Localizer.from_files(
        args.tiles,
        checkpoint,
        args.system,
        prior,
        seed,
        sinks,
        preset=preset,
        overrides=parse_overrides(args.overrides),
        meta={"experiment": drive.name, "n_steps": len(drive)},
        progress=not args.quiet,
        max_step_m=args.max_step_m,
        camera=_camera(drive),
    )
    print(
        f"wag localize: {len(drive)} {_what(drive)} of {drive.folder}, {db.grid.n_tiles:,} tiles "
        f"({db.meta['world']['name']}), system {args.system}, seed {seed}, prior "
        f"{prior.spec()}, settings of {preset}" + (f", live to {url}" if url else "")
    )
    summary = run_drive(
        drive,
        loc,
        paths,
        batch=args.batch or CHUNK,
        realtime_m_s=args.realtime_m_s,
        realtime_stamps=args.realtime_stamps,
        progress=not args.quiet,
        extra_summary={"command": {"preset": preset, "checkpoint": str(checkpoint)}},
    )
    for path in stale:
        path.unlink(missing_ok=True)
    _print_result(summary, time.perf_counter() - t0)
    if summary.get("frames_dropped"):
        print(
            f"--realtime: {summary['frames_dropped']} of {len(drive)} frames dropped (the "
            "localiser was slower than the images; the table's dropped column)"
        )
    if summary.get("mcap_note"):
        print(f"mcap: {summary['mcap_note']}")
    print("outputs: " + "  ".join(str(p) for p in paths.values()))
    for sink in sinks:
        if sink.live_error:
            print(f"the live viewer stopped taking data ({sink.live_error}); the .rrd is whole")
    return 0


def _camera(drive: Any) -> Any:
    """The localiser's camera for ``drive``: the one its ``drive.json`` names, else the
    panorama (``"pano"``) for a panorama drive and the checkpoint's (``None``) for a drive of
    body-frame odometry that names none."""
    if drive.camera is not None:
        return drive.camera
    return "pano" if drive.odometry_body is None else None


def _what(drive: Any) -> str:
    """``"panoramas"``, ``"fov90 views"`` for a camera drive, ``"images"`` for a bag's."""
    if drive.camera is not None:
        return f"{drive.camera.name} views"
    return "panoramas" if drive.odometry_body is None else "images"


def _sinks(rerun: bool, paths: dict, url: str | None) -> list:
    """The step callbacks of the drive: a :class:`wag.rerun_log.RerunLogger` writing the run's
    ``.rrd`` (under its partial name until the run is whole) and streaming to ``url`` if given,
    or none (``--no-rerun``)."""
    if not rerun:
        return []
    from wag.io import partial_path
    from wag.rerun_log import RerunLogger

    flush = 1 if url else 16  # a viewer wants each step as it comes
    return [RerunLogger(partial_path(paths["rrd"]), flush_every=flush, live_url=url)]


def _print_result(summary: dict, took: float) -> None:
    """The final estimate (with the errors when the drive has its truth) and the time per step."""
    m = summary["metrics"]
    line = f"final estimate {m['final_estimate_xy'][0]:.1f}, {m['final_estimate_xy'][1]:.1f} m"
    if "final_estimate_latlon" in m:
        line += " (lat {:.6f}, lon {:.6f})".format(*m["final_estimate_latlon"])
    if "average_error_m" in m:
        line += (
            f"; average error {m['average_error_m']:.1f} m, final {m['final_error_m']:.1f} m, "
            f"convergence step {m['convergence_step']}"
        )
    if "final_heading_deg" in m:
        line += (
            f"; heading {m['final_heading_deg']:.1f} deg (spread "
            f"{m['final_heading_spread_deg']:.1f} deg"
        )
        if m.get("final_heading_error_deg") is not None:
            line += f", error {m['final_heading_error_deg']:.1f} deg"
        line += ")"
    t = summary["timings_s"]
    sim, filt = 1e3 * t["similarity_per_step_median"], 1e3 * t["filter_per_step_median"]
    print(f"{line}  ({took:.1f} s; per step: similarity {sim:.1f} ms, filter {filt:.1f} ms)")
