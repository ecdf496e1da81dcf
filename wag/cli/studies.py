"""``wag diagnose``, ``wag offsets``, ``wag fit-measurement`` and ``wag sensitivity``: the
studies from the command line (what generalises, how sharply the similarity peaks, the
measurement models' fits, the sweeps of sigma and beta; :mod:`wag.studies`,
:mod:`wag.system.fits`)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from wag.cli import add_quiet_option
from wag.config import add_set_option, parse_overrides
from wag.errors import UserError, check_data_root, check_writable_dir, check_writable_file


def register(sub: argparse._SubParsersAction) -> None:
    g = sub.add_parser(
        "diagnose",
        description="For each world seed and network: the true tile's rank among all tiles and "
        "z = max(s) - s_true along each route, the number of look-alike tiles (z < sigma) per "
        "step, and the test region's retrieval table. A '*' marks a world the network was "
        "trained or validated on. Embeddings are cached.",
    )
    g.add_argument(
        "networks",
        nargs="*",
        default=["seen-city-baseline", "seen-city-trinomial", "baseline", "trinomial"],
        metavar="CHECKPOINT",
        help="checkpoint names or paths (default: the seen-city and the shipped networks)",
    )
    g.add_argument("--world-seeds", default="0-4", help="world seeds (default 0-4)")
    g.add_argument("--world", default="chicago", help="world preset (default chicago)")
    g.add_argument("--routes", default=None, help="routes, comma-separated (default: all)")
    g.add_argument("--sigma", type=float, default=0.1, help="look-alike threshold on z (0.1)")
    g.add_argument("--queries", type=int, default=500, help="retrieval queries of each kind")
    g.add_argument("--no-retrieval", dest="retrieval", action="store_false")
    g.add_argument("--json", type=Path, default=None, help="also write rows and per-step values")
    add_quiet_option(g)
    g.set_defaults(func=cmd_diagnose)

    o = sub.add_parser(
        "offsets",
        description="How sharply each network's similarity peaks at the agent's position: the "
        "similarity of street queries to aerial crops (one tile footprint) centred on a lattice "
        "of offsets around the truth, its drop against the distance, and how far the best crop "
        "lies from the truth (what a fine, sub-tile measurement stage could reach). Default: the "
        "shipped networks' validation world 1900.",
    )
    o.add_argument(
        "networks",
        nargs="*",
        default=["baseline", "trinomial", "triplet", "infonce"],
        metavar="CHECKPOINT",
        help="checkpoint names or paths (default: the four shipped networks)",
    )
    o.add_argument("--world-seed", type=int, default=1900, help="world seed (default 1900)")
    o.add_argument("--world", default="chicago", help="world preset (default chicago)")
    o.add_argument("--queries", type=int, default=40, help="street queries of each kind (40)")
    o.add_argument("--half", type=float, default=90.0, help="lattice half-width, m (90)")
    o.add_argument("--step", type=float, default=10.0, help="lattice step, m (10)")
    o.add_argument("--sigma", type=float, default=0.1, help="the drop that counts (0.1)")
    o.add_argument("--figure", type=Path, default=None, help="also write the figure (PNG)")
    add_quiet_option(o)
    o.set_defaults(func=cmd_offsets)

    f = sub.add_parser(
        "fit-measurement",
        description="Maximum-likelihood beta (exponential model) and sigma (Gaussian model) on "
        "validation pairs of each network's validation worlds (never an experiment world), "
        "cached; --ship records them in "
        "wag/system/measurement_fits.json for the shipped checkpoints.",
    )
    f.add_argument(
        "checkpoints", nargs="*", default=["baseline", "trinomial"], metavar="CHECKPOINT"
    )
    f.add_argument(
        "--ship",
        action="store_true",
        help="record the fits in wag/system/measurement_fits.json",
    )
    f.set_defaults(func=cmd_fit)

    from wag.system.presets import SENSITIVITY_GRIDS as GRIDS

    v = sub.add_parser(
        "sensitivity",
        description="Sweep the Gaussian model's sigma (Eq. 4, the wag system) and the "
        "exponential model's beta (Eq. 3, the baseline) on one route over unseen world seeds "
        "and filter seeds, from cached embeddings; print per value the convergence rate, the "
        "median convergence step and the median errors. Runs go under "
        "RUNS_DIR/sensitivity/<sigma|beta>-<value>/ and are reused.",
    )
    v.add_argument("--experiment", default="chicago-c1", help="the route (default chicago-c1)")
    v.add_argument("--world-seeds", default="0-4", help="unseen world seeds (default 0-4)")
    v.add_argument("--seeds", default="0-2", help="filter seeds (default 0-2)")
    for kind, flag in (("sigma", "--sigmas"), ("beta", "--betas")):
        v.add_argument(
            flag,
            default=",".join(f"{x:g}" for x in GRIDS[kind]),
            help=f"comma-separated {kind} values, or none to skip "
            f"(default {','.join(f'{x:g}' for x in GRIDS[kind])})",
        )
    v.add_argument(
        "--quick",
        action="store_true",
        help="synthetic similarity (no network), 2,000 particles, 20 steps: a smoke check "
        "whose numbers mean nothing",
    )
    v.add_argument("--allow-train-world", action="store_true", help="as for `wag run`")
    add_set_option(v, "override a setting other than the swept ones, e.g. --set n_particles=20000")
    v.add_argument("--runs-dir", type=Path, default=Path("runs"), help="default ./runs")
    v.add_argument("--csv", type=Path, default=None, help="also write the table to this CSV")
    add_quiet_option(v)
    v.set_defaults(func=cmd_sensitivity)


def cmd_fit(args: argparse.Namespace) -> int:
    from wag.system.fits import measurement_fit, ship_fit

    check_data_root()
    for name in args.checkpoints:
        fit = ship_fit(name) if args.ship else measurement_fit(name)
        worlds = fit.get("worlds") or [[fit["world"], 0]]
        where = ", ".join(f"{p} seed {k}" for p, k in worlds)
        print(
            f"{name}: beta = {fit['beta']:.4f} (mean d {fit['mean_d']:.4f}), fitted sigma = "
            f"{fit['sigma']:.4f} on {fit['n_pairs']} {fit['split']} pairs of the validation "
            f"worlds {where}; checkpoint sha256 {fit['checkpoint_sha256'][:16]}"
        )
    return 0


def _check_world_preset(world: str) -> None:
    """``--world`` names a world preset, or one line says which exist."""
    from wag.world.config import PRESETS

    if world not in PRESETS:
        raise UserError(f"--world {world!r}: no such preset; choose one of {sorted(PRESETS)}")


def _check_checkpoints(names: list[str]) -> None:
    """Every checkpoint loads (a bad name is one line, exit 2) before any work starts."""
    from wag.nn.checkpoint import load_checkpoint

    for name in names:
        load_checkpoint(name)


def cmd_diagnose(args: argparse.Namespace) -> int:
    from wag.studies.diagnose import diagnose, format_diagnosis
    from wag.system.seeding import parse_seeds
    from wag.world.config import world_config

    try:
        worlds = parse_seeds(args.world_seeds)
    except ValueError as exc:
        raise UserError(str(exc).replace("--seeds", "--world-seeds")) from None
    _check_world_preset(args.world)
    routes = sorted(world_config(args.world)["routes"]["presets"])
    if args.routes:
        wanted = [r.strip() for r in args.routes.split(",") if r.strip()]
        bad = [r for r in wanted if r not in routes]
        if bad:
            raise UserError(f"--routes {args.routes!r}: unknown {bad}; {args.world} has {routes}")
        routes = wanted
    if not (args.sigma > 0) or args.queries < 1:
        raise UserError("--sigma must be > 0 and --queries >= 1")
    _check_checkpoints(args.networks)
    if args.json is not None:
        check_writable_file(args.json, "--json")
    check_data_root()
    rows = diagnose(
        args.networks,
        worlds,
        routes,
        preset=args.world,
        sigma=args.sigma,
        n_queries=args.queries,
        progress=not args.quiet,
        retrieval=args.retrieval,
    )
    print(format_diagnosis(rows, args.sigma))
    if args.json is not None:
        from wag.io import write_json

        write_json(args.json, rows)
        print(f"wrote {args.json}")
    return 0


def cmd_offsets(args: argparse.Namespace) -> int:
    from wag.studies.offsets import format_offsets, offset_profiles

    _check_world_preset(args.world)
    if args.queries < 1 or not (args.step > 0) or args.half < args.step or not (args.sigma > 0):
        raise UserError("need --queries >= 1, --step > 0, --half >= --step and --sigma > 0")
    _check_checkpoints(args.networks)
    if args.figure is not None:
        check_writable_file(args.figure, "--figure")
    check_data_root()
    result = offset_profiles(
        args.networks,
        args.world_seed,
        preset=args.world,
        n_queries=args.queries,
        half_m=args.half,
        step_m=args.step,
        sigma=args.sigma,
        progress=not args.quiet,
    )
    print(format_offsets(result))
    if args.figure is not None:
        from wag.figures.offsets import fig_offsets
        from wag.figures.style import save_png

        save_png(fig_offsets(result), args.figure)
        print(f"wrote {args.figure}")
    return 0


def _sweep_values(text: str, kind: str, flag: str) -> list[float]:
    """``--sigmas 0.05,0.1`` -> ``[0.05, 0.1]``; ``none`` -> ``[]``."""
    from wag.studies.sensitivity import check_values

    if text.strip().lower() == "none":
        return []
    try:
        return check_values(kind, [t for t in text.split(",") if t.strip()])
    except ValueError as exc:
        raise UserError(f"{flag} {text!r}: {exc}") from None


def cmd_sensitivity(args: argparse.Namespace) -> int:
    from wag.io import atomic_path
    from wag.studies import sensitivity as sens
    from wag.system.seeding import parse_seeds

    flags = {"sigma": ("--sigmas", args.sigmas), "beta": ("--betas", args.betas)}
    grids = {k: vs for k, (f, t) in flags.items() if (vs := _sweep_values(t, k, f))}
    if not grids:
        raise UserError("--sigmas none --betas none: nothing to sweep; give values to one")
    try:
        seeds, worlds = parse_seeds(args.seeds), parse_seeds(args.world_seeds)
    except ValueError as exc:
        raise UserError(str(exc).replace("--seeds", "--seeds/--world-seeds")) from None
    overrides = parse_overrides(args.overrides)
    sens.check_overrides(overrides)
    prepare = fingerprint = None
    if args.quick:
        from wag.studies.runs import QUICK_OVERRIDES
        from wag.studies.synthetic import synthetic_fingerprint, synthetic_prepare

        overrides = {**QUICK_OVERRIDES, **overrides}
        prepare, fingerprint = synthetic_prepare, synthetic_fingerprint
    if args.csv is not None:
        check_writable_file(args.csv, "--csv")
    check_writable_dir(args.runs_dir, "--runs-dir")
    check_data_root()
    t0 = time.perf_counter()  # sweeps checks every configuration and world before any work
    rows = sens.sweeps(
        grids,
        worlds,
        seeds,
        args.runs_dir,
        args.experiment,
        prepare,
        fingerprint,
        overrides,
        not args.quiet,
        args.allow_train_world,
    )
    fitted = None if args.quick else sens.fitted_values(args.experiment, overrides)
    table = sens.sensitivity_table(rows, fitted)
    took = time.perf_counter() - t0
    print(f"\n{len(rows)} runs in {took:.1f} s under {args.runs_dir / 'sensitivity'}/")
    if args.quick:
        print("QUICK mode: synthetic similarity (no network); the numbers mean nothing")
    print("\n" + sens.format_sensitivity(table))
    if args.csv is not None:
        with atomic_path(args.csv) as tmp:
            table.to_csv(tmp, index=False)
        print(f"wrote {args.csv}")
    return 0
