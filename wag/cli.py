"""The ``wag`` command. One entry point; each feature module registers its sub-commands.

A module listed in :data:`COMMAND_MODULES` exposes ``register(subparsers)``, which adds its
sub-parsers and sets ``func`` (called with the parsed ``argparse.Namespace``, returning an exit
code) on each.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from wag import __version__

#: Modules that add sub-commands, in the order they appear in ``wag --help``.
COMMAND_MODULES = [
    "wag.data.cli",  # wag data list | verify | fetch-tiles | fetch-panoramas
    "wag.world.cli",  # wag world info | gallery
    "wag.nn.cli",  # wag train | eval-retrieval | embed
    "wag.experiments.cli",  # wag run | table | demo
    "wag.rerun_log.cli",  # wag replay | snapshot
    "wag.figures.cli",  # wag figures
]


def _module_exists(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # the parent package is not there either
        return False


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wag",
        description="Wide-Area Geolocalization: street-to-satellite matching and a city-wide particle filter.",
    )
    parser.add_argument("--version", action="version", version=f"wag {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        if not _module_exists(name):  # a feature module not written yet
            continue
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if args.command is None else 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
