"""The ``wag`` command. One entry point; each module of this package registers one group of
sub-commands (``wag.cli.nn``: train, eval-retrieval, eval-styles, embed; ...).

:data:`COMMANDS` lists every sub-command with the module that registers it and its line in
``wag --help``. A module exposes ``register(subparsers)``, which adds its sub-parsers and sets
``func`` (called with the parsed ``argparse.Namespace``, returning an exit code) on each. Only
the module of the command being run is imported, so ``wag --help`` starts without torch.

User mistakes (:func:`wag.errors.is_user_error`: a bad name, value or path) end in one line,
``wag COMMAND: message``, and exit code 2; any other exception is a bug and keeps its traceback.
SIGTERM is handled like Ctrl-C (:class:`Terminated`, a ``KeyboardInterrupt``): the same clean-up
runs (no temporary file left, the finished files intact), then one line and exit code 143.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sys
import threading
from collections.abc import Iterable

from wag.errors import is_user_error, user_message
from wag.version import __version__

#: Every sub-command, in the order of ``wag --help``: the module that registers it, and its help.
COMMANDS: dict[str, tuple[str, str]] = {
    "data": (
        "wag.cli.data",
        "list and verify datasets, checkpoints and artefacts (data_manifest.yaml); fetch imagery",
    ),
    "world": (
        "wag.cli.world",
        "the synthetic world: facts about a preset, its gallery, a route as a recorded drive",
    ),
    "train": ("wag.cli.nn", "train the Siamese network (presets: baseline, trinomial, tiny)"),
    "eval-retrieval": (
        "wag.cli.nn",
        "recall@k of checkpoints on positive and semi-positive queries",
    ),
    "eval-styles": (
        "wag.cli.nn",
        "VIGOR's same-area and cross-area protocols: recall@k on every city style and Singapore",
    ),
    "embed": (
        "wag.cli.nn",
        "embed every tile of a world's grid (--out: a tile database file), or a route's "
        "panoramas (cached, resumable)",
    ),
    "run": ("wag.cli.experiments", "run experiments with the paper's settings over seeds"),
    "table": (
        "wag.cli.experiments",
        "reprint the results table from the summaries under --runs-dir",
    ),
    "demo": (
        "wag.cli.experiments",
        "the main job: Singapore and Chicago C-1, WAG vs the baseline, one seed",
    ),
    "diagnose": (
        "wag.cli.studies",
        "what generalises: true-tile rank, z and look-alikes along the routes of unseen worlds",
    ),
    "offsets": (
        "wag.cli.studies",
        "how sharply the similarity peaks at the agent: crops at offsets (toward a fine stage)",
    ),
    "fit-measurement": (
        "wag.cli.studies",
        "fit the measurement models of checkpoints on validation pairs",
    ),
    "sensitivity": (
        "wag.cli.studies",
        "sweep sigma (Eq. 4) and beta (Eq. 3) on unseen worlds: shape or tuning?",
    ),
    "localize": (
        "wag.cli.localize",
        "localise a recorded drive (panoramas + drive.csv) against a tile database, "
        "optionally live in Rerun",
    ),
    "replay": (
        "wag.cli.replay",
        "open the Rerun viewer on a run's .rrd (runs/<experiment>/<system>-seed<k>.rrd)",
    ),
    "snapshot": (
        "wag.cli.replay",
        "render a run's .rrd to a PNG with the headless viewer (needs Vulkan: Debian packages "
        "mesa-vulkan-drivers libvulkan1)",
    ),
    "figures": ("wag.cli.figures", "write every figure and table of the paper as PNG / Markdown"),
}


def add_quiet_option(
    p: argparse.ArgumentParser, dest: str = "quiet", help: str = "no progress bars"
) -> None:
    """``-q/--quiet``, the one documented spelling of "no progress bars", with ``--no-progress``
    as its alias (every command that shows progress takes both); ``dest`` keeps each
    handler's name for it (``quiet`` or ``no_progress``)."""
    p.add_argument("-q", "--quiet", "--no-progress", dest=dest, action="store_true", help=help)


class _Registry:
    """What a module's ``register`` receives: the sub-parsers action, whose ``add_parser`` takes
    the command's help line (and description, unless given) from :data:`COMMANDS` and refuses a
    command that the table does not give to this module."""

    def __init__(self, sub: argparse._SubParsersAction, module: str) -> None:
        self._sub, self._module = sub, module

    def add_parser(self, name: str, **kwargs) -> argparse.ArgumentParser:
        owner, line = COMMANDS.get(name, (None, ""))
        if owner != self._module:
            raise RuntimeError(
                f"{self._module} registers the command {name!r}, which wag.cli.COMMANDS gives to "
                f"{owner}; list it there"
            )
        kwargs.setdefault("help", line)
        kwargs.setdefault("description", line[:1].upper() + line[1:] + ".")
        return self._sub.add_parser(name, **kwargs)


def build_parser(commands: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The ``wag`` parser. The modules of ``commands`` (default: every command) are imported and
    register their sub-parsers in full; the other commands are listed by name and help only."""
    wanted = set(COMMANDS) if commands is None else set(commands)
    parser = argparse.ArgumentParser(
        prog="wag",
        description="Wide-Area Geolocalization: street-to-satellite matching and a city-wide "
        "particle filter.",
    )
    parser.add_argument("--version", action="version", version=f"wag {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    modules = {COMMANDS[c][0] for c in wanted if c in COMMANDS}
    for name, (module, line) in COMMANDS.items():
        if module not in modules:
            sub.add_parser(name, help=line, add_help=False)
        elif name not in sub.choices:  # a module registers all its commands at its first one
            importlib.import_module(module).register(_Registry(sub, module))
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The sub-command named on the command line (the first word that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None)


def _command_name(args: argparse.Namespace) -> str:
    """``run``, ``data verify``, ``world gallery``: how an error message names the command."""
    sub = getattr(args, "data_command", None) or getattr(args, "world_command", None)
    return f"{args.command} {sub}" if sub else str(args.command)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C so that the same clean-up runs."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(f"signal {signum}")


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM raises :class:`Terminated` while the command runs (the main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser([c for c in [_command_of(argv)] if c in COMMANDS])
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if args.command is None else 2
    try:
        with _sigterm_as_interrupt():
            return int(args.func(args) or 0)
    except Terminated:
        print("terminated (SIGTERM); rerun the same command to resume", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except Exception as exc:
        if not is_user_error(exc):
            raise
        print(f"wag {_command_name(args)}: {user_message(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
