"""``wag run``, ``wag table`` and ``wag demo``: the paper's experiments from the command line."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from wag.config import ConfigError, parse_overrides

#: Experiment groups accepted besides the preset names.
EXPERIMENT_GROUPS = {
    "chicago": ["chicago-c1", "chicago-c2", "chicago-c3"],
    "all": ["chicago-c1", "chicago-c2", "chicago-c3", "singapore"],
}
#: What ``wag demo`` runs: Singapore and Chicago C-1, WAG and the baseline, one seed.
DEMO_EXPERIMENTS = ("singapore", "chicago-c1")
DEMO_SYSTEMS = ("wag", "baseline")


def _names(values: list[str], valid: dict, groups: dict[str, list[str]], what: str) -> list[str]:
    out: list[str] = []
    for v in values:
        for name in v.split(","):
            name = name.strip()
            if not name:
                continue
            expanded = groups.get(name, [name])
            for e in expanded:
                if e not in valid:
                    raise ConfigError(
                        f"unknown {what} {e!r}; valid: {sorted(valid)} or {sorted(groups)}"
                    )
                if e not in out:
                    out.append(e)
    return out


def register(sub: argparse._SubParsersAction) -> None:
    from wag.experiments.presets import EXPERIMENTS, SYSTEMS

    p = sub.add_parser(
        "run",
        help="run experiments with the paper's settings over seeds",
        description="Run the paper's experiments (presets: "
        + ", ".join(EXPERIMENTS)
        + "; groups: chicago, all) for the given systems and seeds, write per-step tables, "
        "summaries and Rerun recordings under --runs-dir, and print the results next to "
        "the paper's.",
    )
    p.add_argument("experiments", nargs="+", metavar="EXPERIMENT", help="preset name(s) or group")
    p.add_argument(
        "--system",
        "-s",
        nargs="+",
        default=["wag"],
        metavar="SYSTEM",
        help=f"system(s): {', '.join(SYSTEMS)}, or all (default wag)",
    )
    p.add_argument("--seeds", default="0", help="seed numbers, e.g. 0-9 or 0,3,5-7 (default 0)")
    _common(p)
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a setting, e.g. --set n_particles=20000 --set embedding.storage_dtype=int8",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="redo runs whose outputs are up to date"
    )
    p.set_defaults(func=cmd_run)

    t = sub.add_parser(
        "table", help="reprint the results table from the summaries under --runs-dir"
    )
    t.add_argument(
        "experiments", nargs="*", metavar="EXPERIMENT", help="only these (default all found)"
    )
    t.add_argument(
        "--runs-dir",
        type=Path,
        default=Path("runs"),
        help="root of the run outputs (default ./runs)",
    )
    t.add_argument(
        "--csv", type=Path, default=None, help="also write the aggregated table to this CSV file"
    )
    t.set_defaults(func=cmd_table)

    d = sub.add_parser(
        "demo",
        help="the main job: Singapore and Chicago C-1, WAG vs the baseline, one seed",
        description="Localise on the built-in synthetic Singapore and Chicago (path C-1) with "
        "WAG and the baseline on the shipped checkpoints, print the table next to the "
        "paper's and where the outputs are. Caches make a second run fast.",
    )
    d.add_argument("--seed", type=int, default=0, help="seed number (default 0)")
    _common(d)
    d.set_defaults(func=cmd_demo)

    f = sub.add_parser(
        "fit-measurement",
        help="fit the measurement models of checkpoints on validation pairs",
        description="Maximum-likelihood beta (exponential model) and sigma (Gaussian model) on "
        "validation pairs of the Chicago world, cached; --ship records them in "
        "wag/experiments/measurement_fits.json for the shipped checkpoints.",
    )
    f.add_argument(
        "checkpoints", nargs="*", default=["baseline", "trinomial"], metavar="CHECKPOINT"
    )
    f.add_argument(
        "--ship",
        action="store_true",
        help="record the fits in wag/experiments/measurement_fits.json",
    )
    f.set_defaults(func=cmd_fit)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--runs-dir",
        type=Path,
        default=Path("runs"),
        help="root of the run outputs (default ./runs)",
    )
    p.add_argument(
        "--no-rerun", dest="rerun", action="store_false", help="do not write Rerun recordings"
    )
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bars")


def cmd_run(args: argparse.Namespace) -> int:
    from wag.experiments.presets import EXPERIMENTS, SYSTEMS
    from wag.experiments.runner import run_many
    from wag.experiments.seeding import parse_seeds
    from wag.experiments.table import results_text

    try:
        experiments = _names(args.experiments, EXPERIMENTS, EXPERIMENT_GROUPS, "experiment")
        systems = _names(args.system, SYSTEMS, {"all": list(SYSTEMS)}, "system")
        seeds = parse_seeds(args.seeds)
        overrides = parse_overrides(args.overrides)
    except (ConfigError, ValueError) as exc:
        print(f"wag run: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        run_many(
            experiments,
            systems,
            seeds,
            args.runs_dir,
            overrides,
            overwrite=args.overwrite,
            rerun=args.rerun,
            progress=not args.quiet,
        )
    except ConfigError as exc:
        print(f"wag run: {exc}", file=sys.stderr)
        return 2
    print(
        f"\n{len(experiments) * len(systems) * len(seeds)} runs in {time.perf_counter() - t0:.1f} s; "
        f"outputs under {args.runs_dir}/\n"
    )
    print(results_text(args.runs_dir, experiments))
    return 0


def cmd_table(args: argparse.Namespace) -> int:
    from wag.experiments.table import aggregate, format_results, load_summaries
    from wag.io import atomic_path

    agg = aggregate(load_summaries(args.runs_dir, args.experiments or None))
    print(format_results(agg))
    if args.csv is not None and not agg.empty:
        with atomic_path(args.csv) as tmp:
            agg.to_csv(tmp, index=False)
        print(f"wrote {args.csv}")
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from wag.experiments.inputs import measurement_fit, ship_fit

    for name in args.checkpoints:
        fit = ship_fit(name) if args.ship else measurement_fit(name)
        print(
            f"{name}: beta = {fit['beta']:.4f} (mean d {fit['mean_d']:.4f}), fitted sigma = {fit['sigma']:.4f} "
            f"on {fit['n_pairs']} {fit['world']} {fit['split']} pairs; checkpoint sha256 {fit['checkpoint_sha256'][:16]}"
        )
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from wag.experiments.runner import run_many, run_paths
    from wag.experiments.table import results_text

    t0 = time.perf_counter()
    print(
        f"wag demo: {', '.join(DEMO_EXPERIMENTS)} x {', '.join(DEMO_SYSTEMS)}, seed {args.seed} "
        f"(embeddings are cached under the data root; a second run reuses them)\n"
    )
    run_many(
        DEMO_EXPERIMENTS,
        DEMO_SYSTEMS,
        [args.seed],
        args.runs_dir,
        rerun=args.rerun,
        progress=not args.quiet,
    )
    took = time.perf_counter() - t0
    print(f"\ndemo finished in {took:.1f} s\n")
    print(results_text(args.runs_dir, DEMO_EXPERIMENTS))
    print("outputs:")
    for exp in DEMO_EXPERIMENTS:
        for system in DEMO_SYSTEMS:
            paths = run_paths(args.runs_dir, exp, system, args.seed)
            shown = [paths["table"], paths["summary"]] + ([paths["rrd"]] if args.rerun else [])
            print("  " + "  ".join(str(p) for p in shown))
    if args.rerun:
        print(
            f"\nview a run in Rerun: rerun {run_paths(args.runs_dir, DEMO_EXPERIMENTS[1], 'wag', args.seed)['rrd']}"
        )
    print(f"reprint the table: wag table --runs-dir {args.runs_dir}")
    return 0
