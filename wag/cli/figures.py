"""``wag figures -o DIR [--quick] [--only GROUP,...] [--notebooks] [--clear-notebooks]``.

Writes every figure of the paper as PNG (and the tables as Markdown/CSV) under ``DIR``, from the
project's own runs, without Jupyter (:mod:`wag.cli.figures_groups`: the studies, then the
drawing). ``--notebooks`` also executes the notebooks into ``DIR/notebooks/`` (with outputs);
``--clear-notebooks`` strips outputs from the committed notebooks and exits.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from wag.errors import UserError, check_data_root, check_writable_dir

#: The figure groups of wag.cli.figures_groups.GROUPS, in notebook order (named here so that
#: ``wag figures --help`` imports no matplotlib; a test keeps the two equal).
GROUP_NAMES = (
    "loss",
    "measurement",
    "chicago",
    "singapore",
    "compute",
    "global",
    "fov",
    "kidnap",
)


def register(sub: argparse._SubParsersAction) -> None:

    p = sub.add_parser(
        "figures",
        description="Write every figure of the paper as PNG and every table as Markdown and CSV "
        "under OUT, from the project's own runs, without Jupyter. Full mode reuses the "
        "runs under --runs-dir and makes the missing ones (hours on a CPU); --quick "
        "makes tiny ones (minutes). Groups follow the notebooks: loss (01), "
        "measurement (02), chicago (03), singapore (04), compute (05); global: the Chicago "
        "paths from no initial guess (beyond the paper); fov: the paths seen by a limited "
        "field-of-view camera with an unknown heading (beyond the paper, ReWAG's setting); "
        "kidnap: a kidnapped agent and its recovery (beyond the paper).",
    )
    p.add_argument(
        "-o", "--out", type=Path, default=Path("reports"), help="output folder (default: reports)"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="small runs (few steps, particles and seeds): minutes, for tests and smoke checks",
    )
    p.add_argument(
        "--only",
        default=None,
        help=f"comma-separated groups to build (default: all): {','.join(GROUP_NAMES)}",
    )
    p.add_argument(
        "--runs-dir",
        type=Path,
        default=Path("runs"),
        help="where the experiment runs live / are written (default: runs; --quick uses DIR/runs)",
    )
    p.add_argument(
        "--no-train",
        dest="train",
        action="store_false",
        help="full mode: do not train the loss ablation's extra networks (triplet, InfoNCE); "
        "use those present",
    )
    p.add_argument(
        "--notebooks", action="store_true", help="also execute the notebooks into DIR/notebooks/"
    )
    p.add_argument(
        "--publish",
        type=Path,
        default=None,
        metavar="DOCS",
        help="then copy the reference figures (256-colour PNG) and tables from OUT to DOCS "
        "(e.g. docs)",
    )
    p.add_argument(
        "--clear-notebooks",
        action="store_true",
        help="strip outputs from notebooks/*.ipynb (before committing) and exit",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from wag.figures import notebooks as nbs

    if args.clear_notebooks:
        for path in nbs.notebook_paths():
            if nbs.clear_outputs(path):
                print(f"cleared {path}")
        return 0
    from wag.cli.figures_groups import GROUPS, build

    groups = (
        list(GROUPS)
        if args.only is None
        else [g.strip() for g in args.only.split(",") if g.strip()]
    )
    if not groups:
        raise UserError(
            f"--only {args.only!r} names no group; give one or more of {','.join(GROUPS)}, "
            "or leave --only out for all"
        )
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        raise UserError(f"--only {args.only}: unknown group(s) {unknown}; valid: {list(GROUPS)}")
    runs_dir = args.out / "runs" if args.quick and args.runs_dir == Path("runs") else args.runs_dir
    check_writable_dir(args.out, "-o")
    check_writable_dir(runs_dir, "--runs-dir")
    if args.publish is not None:
        check_writable_dir(args.publish, "--publish")
    check_data_root()
    paths = build(args.out, groups=groups, quick=args.quick, runs_dir=runs_dir, train=args.train)
    for p in paths:
        print(p)
    if args.publish is not None:
        _publish(args.out, args.publish)
    if args.notebooks:
        for path in nbs.notebook_paths():
            t0 = time.perf_counter()
            _, took = nbs.execute_notebook(
                path,
                {"QUICK": bool(args.quick)},
                timeout_s=6 * 3600,
                output_path=args.out / "notebooks" / path.name,
            )
            print(
                f"executed {path.name} in {took:.0f} s -> {args.out / 'notebooks' / path.name}"
                f" ({time.perf_counter() - t0:.0f} s with start-up)"
            )
    return 0


def _publish(out: Path, docs: Path) -> None:
    """Copy the reference set to ``docs``; when that is the repository's docs/, keep the
    manifest's checksums and the README's headline table (wag.figures.headline) true."""
    from wag.cli.figures_groups import publish_reference

    for p in publish_reference(out, docs):
        print(f"published {p}")
    from wag.data.manifest import default_manifest_path

    repo = default_manifest_path().parent
    if Path(docs).resolve() != (repo / "docs").resolve():
        return
    from wag.nn.manifest_entries import refresh_files

    ref = sorted({*(repo / "docs").glob("fig_*.png"), *(repo / "docs").glob("table_*.md")})
    print(f"updated {refresh_files('reference-figures', ref)}: reference-figures")
    from wag.figures.headline import refresh_readme

    if (repo / "README.md").exists() and refresh_readme(repo / "README.md", repo / "docs"):
        print(f"updated {repo / 'README.md'}: the headline table")
