"""``wag replay FILE.rrd [--web]`` and ``wag snapshot FILE.rrd --step N -o shot.png``.

Registered by :mod:`wag.cli`; :mod:`wag.rerun_log` (and with it rerun) is imported only when one
of these commands runs, so the rest of the ``wag`` command starts fast.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wag.errors import UserError, check_writable_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay")
    p.add_argument("file", help="the .rrd recording")
    p.add_argument(
        "--web",
        action="store_true",
        help="serve the bundled web viewer (http://localhost:9090) instead of opening a window",
    )
    p.add_argument(
        "--bind",
        default="127.0.0.1",
        metavar="ADDRESS",
        help="with --web: the address to serve on (default 127.0.0.1, this machine only; "
        "0.0.0.0 serves every network)",
    )
    p.add_argument(
        "--port", type=int, default=9090, help="with --web: the web viewer's port (default 9090)"
    )
    p.set_defaults(func=cmd_replay)

    s = sub.add_parser("snapshot")
    s.add_argument("file", help="the .rrd recording")
    s.add_argument(
        "--step",
        type=int,
        default=None,
        help="time cursor on the step timeline (default: the last step)",
    )
    s.add_argument(
        "-o", "--output", default=None, help="PNG to write (default: FILE with -step<N>.png)"
    )
    s.add_argument("--width", type=int, default=1600, help="image width in pixels (default 1600)")
    s.add_argument("--height", type=int, default=900, help="image height in pixels (default 900)")
    s.add_argument(
        "--timeout", type=float, default=90.0, help="seconds before giving up (default 90)"
    )
    s.set_defaults(func=cmd_snapshot)


def cmd_replay(args: argparse.Namespace) -> int:
    from wag import rerun_log

    if not 0 < args.port < 65536:
        raise UserError(f"--port {args.port}: must be in 1..65535")
    return rerun_log.replay(args.file, web=args.web, bind=args.bind, port=args.port)


def cmd_snapshot(args: argparse.Namespace) -> int:
    from wag import rerun_log

    if args.width < 64 or args.height < 64:
        raise UserError(
            f"--width/--height must be at least 64 pixels; got {args.width}x{args.height}"
        )
    if args.timeout <= 0:
        raise UserError(f"--timeout {args.timeout}: must be a positive number of seconds")
    src = Path(args.file)
    out = (
        Path(args.output)
        if args.output
        else src.with_name(f"{src.stem}-step{'last' if args.step is None else args.step}.png")
    )
    check_writable_file(out, "-o")
    try:
        path = rerun_log.snapshot(
            src, out, step=args.step, width=args.width, height=args.height, timeout_s=args.timeout
        )
    except rerun_log.SnapshotUnavailable as exc:
        print(f"wag snapshot: {exc}", file=sys.stderr)
        return 3
    print(f"wrote {path} ({args.width}x{args.height})")
    return 0
