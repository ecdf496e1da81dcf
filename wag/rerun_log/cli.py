"""``wag replay FILE.rrd`` and ``wag snapshot FILE.rrd --step N -o shot.png``.

``wag.rerun_log`` (and with it rerun) is imported only when one of these commands runs, so the
rest of the ``wag`` command starts fast.
"""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="open the Rerun viewer on a run's .rrd (runs/<experiment>/<system>-seed<k>.rrd)",
    )
    p.add_argument("file", help="the .rrd recording")
    p.add_argument(
        "--web",
        action="store_true",
        help="serve the bundled web viewer on http://localhost:9090 instead of opening a window",
    )
    p.set_defaults(func=cmd_replay)

    s = sub.add_parser(
        "snapshot",
        help="render a run's .rrd to a PNG with the headless viewer (needs Vulkan: "
        "Debian packages mesa-vulkan-drivers libvulkan1)",
    )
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

    try:
        return rerun_log.replay(args.file, web=args.web)
    except (FileNotFoundError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def cmd_snapshot(args: argparse.Namespace) -> int:
    from pathlib import Path

    from wag import rerun_log

    if args.width < 64 or args.height < 64:
        print(
            f"error: --width/--height must be at least 64 pixels; got {args.width}x{args.height}",
            file=sys.stderr,
        )
        return 2
    src = Path(args.file)
    out = (
        Path(args.output)
        if args.output
        else src.with_name(f"{src.stem}-step{'last' if args.step is None else args.step}.png")
    )
    try:
        path = rerun_log.snapshot(
            src, out, step=args.step, width=args.width, height=args.height, timeout_s=args.timeout
        )
    except rerun_log.SnapshotUnavailable as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({args.width}x{args.height})")
    return 0
