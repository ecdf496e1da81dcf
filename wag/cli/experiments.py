"""``wag run``, ``wag table`` and ``wag demo``: the paper's experiments from the command line."""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from wag.cli import add_quiet_option
from wag.config import ConfigError, add_set_option, parse_overrides
from wag.errors import UserError, check_data_root, check_writable_dir, check_writable_file

#: Experiment groups accepted besides the preset names.
EXPERIMENT_GROUPS = {
    "chicago": ["chicago-c1", "chicago-c2", "chicago-c3"],
    "all": ["chicago-c1", "chicago-c2", "chicago-c3", "singapore"],
    "global": ["chicago-c1-global", "chicago-c2-global", "chicago-c3-global"],
    # a limited field of view, unknown heading (issue 28)
    "fov": [f"chicago-c{k}-fov{f}" for f in (90, 72) for k in (1, 2, 3)],
    "kidnap": [f"chicago-c{k}-kidnap" for k in (1, 2, 3)],
}
#: What ``wag demo`` runs: Singapore and Chicago C-1, WAG and the baseline, one seed.
DEMO_EXPERIMENTS = ("singapore", "chicago-c1")
#: WAG, the baseline, and dead reckoning alone: the floor both have to beat.
DEMO_SYSTEMS = ("wag", "baseline", "odometry")
#: The most runs one ``wag run`` plans (seeds x world seeds x experiments x systems), checked
#: before any configuration is made.
MAX_RUNS = 100_000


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
    from wag.system.presets import EXPERIMENTS, SYSTEMS

    p = sub.add_parser(
        "run",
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
    p.add_argument(
        "--world-seeds",
        default=None,
        metavar="SEEDS",
        help="run in these world seeds of each experiment's city, e.g. 0-4 (default: the "
        "experiment's world, seed 0); runs of world N are named <system>-wN-seed<k>",
    )
    p.add_argument(
        "--allow-train-world",
        action="store_true",
        help="run a network in a world it was trained or validated on (a seen-city reference; "
        "refused by default)",
    )
    _common(p)
    add_set_option(
        p, "override a setting, e.g. --set n_particles=20000 --set embedding.storage_dtype=int8"
    )
    p.add_argument(
        "--overwrite", action="store_true", help="redo runs whose outputs are up to date"
    )
    from wag.distributed.cluster import add_ray_options

    add_ray_options(p, "each (experiment, system, seed) run as a Ray task")
    p.set_defaults(func=cmd_run)

    t = sub.add_parser("table")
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
    t.add_argument(
        "--precision",
        action="store_true",
        help="also print how precise the localised runs are: the error after convergence, the "
        "odometry's noise per step and the coarse-to-fine stage's share and time",
    )
    t.set_defaults(func=cmd_table)

    d = sub.add_parser(
        "demo",
        description="Localise on the built-in synthetic Singapore and Chicago (path C-1) with "
        "WAG and the baseline on the shipped checkpoints, print the table next to the "
        "paper's and where the outputs are. Caches make a second run fast.",
    )
    d.add_argument("--seed", type=int, default=0, help="seed number (default 0)")
    _common(d)
    d.set_defaults(func=cmd_demo)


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
    add_quiet_option(p)


def _made_and_reused(outcomes: list) -> str:
    """``"3 runs made, 1 reused"`` from :func:`wag.experiments.runner.run_many`'s outcomes."""
    n_runs = len(outcomes)
    made = sum(1 for o in outcomes if o.ran)
    runs = f"{made} run{'s' * (made != 1)} made"
    if made == 0:
        return f"all {n_runs} runs reused" if n_runs > 1 else "1 run reused"
    return f"{runs}, {n_runs - made} reused" if made < n_runs else runs


def wag_command() -> str:
    """How to call ``wag`` from the user's shell: ``wag`` when it is on PATH, else the virtual
    environment's script (``.venv/bin/wag``), else ``python -m wag``."""
    script = Path(sys.executable).parent / "wag"
    found = shutil.which("wag")
    if found and (not script.exists() or Path(found).resolve() == script.resolve()):
        return "wag"
    return _shown(script) if script.exists() else f"{_shown(Path(sys.executable))} -m wag"


def _shown(path: Path) -> str:
    """``path`` relative to the working folder when it lies inside it."""
    try:
        return str(path.absolute().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _warner(command: str):
    """``warn`` for :func:`wag.experiments.table.load_summaries`: one line on stderr."""

    def warn(message: str) -> None:
        print(f"wag {command}: warning: {message}", file=sys.stderr)

    return warn


def _check_outputs(runs_dir: Path) -> None:
    check_writable_dir(runs_dir, "--runs-dir")
    check_data_root()


def cmd_run(args: argparse.Namespace) -> int:
    from wag.distributed.cluster import ray_settings
    from wag.experiments.runner import run_many
    from wag.experiments.table import results_text
    from wag.nn.unseen import check_unseen
    from wag.system.presets import EXPERIMENTS, SYSTEMS, make_config
    from wag.system.seeding import parse_seeds

    ray = ray_settings(args)  # before any work: Ray installed, the options consistent
    experiments = _names(args.experiments, EXPERIMENTS, EXPERIMENT_GROUPS, "experiment")
    systems = _names(args.system, SYSTEMS, {"all": list(SYSTEMS)}, "system")
    try:
        seeds = parse_seeds(args.seeds)
        worlds = None if args.world_seeds is None else parse_seeds(args.world_seeds)
    except ValueError as exc:
        raise UserError(str(exc).replace("--seeds", "--seeds/--world-seeds")) from None
    n_runs = len(seeds) * len(worlds or [0]) * len(experiments) * len(systems)
    if n_runs > MAX_RUNS:
        raise UserError(
            f"--seeds/--world-seeds: {len(seeds):,} seeds x {len(worlds or [0]):,} worlds x "
            f"{len(experiments)} experiments x {len(systems)} systems is {n_runs:,} runs, more "
            f"than {MAX_RUNS:,} a command; run fewer seeds at a time"
        )
    overrides = parse_overrides(args.overrides)
    per_world = [overrides] if worlds is None else [_with_world(overrides, w) for w in worlds]
    confs = [make_config(e, s, o) for o in per_world for e in experiments for s in systems]
    check_unseen(confs, args.allow_train_world)  # every configuration checked before any work
    _check_outputs(args.runs_dir)
    t0 = time.perf_counter()
    outcomes = run_many(  # every world's runs in one sweep (one pool of Ray tasks with --ray)
        experiments,
        systems,
        seeds,
        args.runs_dir,
        per_world,
        overwrite=args.overwrite,
        rerun=args.rerun,
        progress=not args.quiet,
        allow_train_world=args.allow_train_world,
        executor=None if ray is None else _ray_sweep(ray),
    )
    print(
        f"\n{_made_and_reused(outcomes)} in {time.perf_counter() - t0:.1f} s; "
        f"outputs under {args.runs_dir}/\n"
    )
    print(results_text(args.runs_dir, experiments, _warner("run")))
    return 0


def _ray_sweep(ray: dict) -> object:
    from wag.distributed.sweep import RaySweep

    return RaySweep(ray["address"], ray["num_cpus"], ray["timeout_s"])


def _with_world(overrides: dict, seed: int) -> dict:
    """``overrides`` with ``world.seed`` set (``--world-seeds``)."""
    out = {**overrides, "world": {**(overrides.get("world") or {}), "seed": int(seed)}}
    return out


def cmd_table(args: argparse.Namespace) -> int:
    from wag.experiments.table import aggregate, format_results, load_summaries
    from wag.io import atomic_path
    from wag.system.presets import EXPERIMENTS

    wanted = _names(args.experiments, EXPERIMENTS, EXPERIMENT_GROUPS, "experiment")
    if args.csv is not None:
        check_writable_file(args.csv, "--csv")
    if not args.runs_dir.is_dir():
        raise UserError(
            f"--runs-dir {args.runs_dir}: no such folder; make runs with `wag run EXPERIMENT` "
            f"or `wag demo`, or point --runs-dir at their folder"
        )
    agg = aggregate(load_summaries(args.runs_dir, wanted or None, _warner("table")))
    if agg.empty:
        which = f" of {', '.join(wanted)}" if wanted else ""
        raise UserError(
            f"--runs-dir {args.runs_dir}: no run summaries{which} there; make them with "
            f"`wag run {' '.join(wanted) or 'EXPERIMENT'}` or `wag demo`"
        )
    print(format_results(agg))
    if args.precision:
        from wag.experiments.table import format_precision, precision_rows

        print(format_precision(precision_rows(args.runs_dir, wanted or None, warn=lambda m: None)))
    if args.csv is not None:
        with atomic_path(args.csv) as tmp:
            agg.to_csv(tmp, index=False)
        print(f"wrote {args.csv}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from wag.experiments.runner import run_many, run_paths
    from wag.experiments.table import results_text
    from wag.system.presets import make_config

    if args.seed < 0:
        raise UserError(f"--seed {args.seed}: a seed number must be >= 0, e.g. --seed 0")
    for e in DEMO_EXPERIMENTS:
        for s in DEMO_SYSTEMS:
            make_config(e, s)
    _check_outputs(args.runs_dir)
    t0 = time.perf_counter()
    print(
        f"wag demo: {', '.join(DEMO_EXPERIMENTS)} x {', '.join(DEMO_SYSTEMS)}, seed {args.seed} "
        f"(embeddings are cached under the data root; a second run reuses them)\n"
    )
    outcomes = run_many(
        DEMO_EXPERIMENTS,
        DEMO_SYSTEMS,
        [args.seed],
        args.runs_dir,
        rerun=args.rerun,
        progress=not args.quiet,
    )
    took = time.perf_counter() - t0
    print(f"\ndemo finished in {took:.1f} s ({_made_and_reused(outcomes)})\n")
    print(results_text(args.runs_dir, DEMO_EXPERIMENTS, _warner("demo")))
    print("outputs:")
    for exp in DEMO_EXPERIMENTS:
        for system in DEMO_SYSTEMS:
            paths = run_paths(args.runs_dir, exp, system, args.seed)
            shown = [paths["table"], paths["summary"]] + ([paths["rrd"]] if args.rerun else [])
            print("  " + "  ".join(str(p) for p in shown))
    wag = wag_command()
    print()
    if args.rerun:
        rrd = run_paths(args.runs_dir, DEMO_EXPERIMENTS[1], "wag", args.seed)["rrd"]
        print(f"view a run in Rerun: {wag} replay {rrd}")
    print(f"reprint the table:   {wag} table --runs-dir {args.runs_dir}")
    if wag != "wag":
        activate = _shown(Path(sys.executable).parent / "activate")
        print(f"(or run `source {activate}` once, then plain `wag ...`)")
    return 0
