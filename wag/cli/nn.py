"""``wag train CONFIG``, ``wag eval-retrieval CKPT``, ``wag eval-styles CKPT`` and
``wag embed WORLD CKPT [--out TILES.npz]``: the Siamese network from the command line."""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import time
from pathlib import Path

from wag.cli import add_quiet_option
from wag.config import add_set_option, load_yaml, parse_overrides
from wag.errors import (
    UserError,
    check_data_root,
    check_writable_dir,
    check_writable_file,
    is_user_error,
)

#: What a WORLD argument may be (``wag embed``, ``wag eval-retrieval --world``).
WORLD_HELP = (
    "chicago | singapore | manhattan | seattle | sanfrancisco (synthetic presets), real:AREA "
    "(an area fetched with wag data fetch-tiles, under $WAG_DATA/real, or real:PATH) or "
    "vigor:ROOT[:CITY] (a VIGOR city, default Chicago)"
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train")
    p.add_argument(
        "config",
        nargs="?",
        default=None,
        help="preset name (baseline | trinomial | pose | tiny) or a YAML file "
        "{preset: ..., <overrides>}; with --camera, default pose",
    )
    add_set_option(p, "override a configuration value, e.g. --set optim.epochs=5 (repeatable)")
    p.add_argument(
        "--out", default=None, help="run folder (default: runs/train/<preset>); rerun to resume"
    )
    p.add_argument("--export", default=None, help="copy final.pt here when training is complete")
    p.add_argument(
        "--data",
        default=None,
        choices=["world", "vigor"],
        help="training data source (default: the preset's, the synthetic world); "
        "vigor needs --root",
    )
    p.add_argument(
        "--root", default=None, help="dataset folder for --data vigor (holds <City>/ and splits/)"
    )
    p.add_argument(
        "--protocol", default=None, choices=["same", "cross"], help="VIGOR protocol (default same)"
    )
    p.add_argument(
        "--styles",
        default=None,
        metavar="A,B,...",
        help="train on these synthetic city styles (e.g. manhattan,seattle,sanfrancisco,chicago): "
        "each style's worlds --world-seeds, validated on its worlds --val-seeds",
    )
    p.add_argument(
        "--world-seeds",
        default=None,
        help="training world seeds of each style with --styles (default 1000-1015)",
    )
    p.add_argument(
        "--val-seeds", default=None, help="validation world seeds of each style (default 1900)"
    )
    p.add_argument(
        "--camera",
        default=None,
        metavar="NAME",
        help="train the pose-aware network (ReWAG) for this limited-FOV camera: fov90, fov72, "
        "fov60-100 (a field of view drawn per sample); sets data.camera and model.kind pose",
    )
    add_quiet_option(p, "no_progress")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("eval-retrieval")
    p.add_argument("ckpt", nargs="+", help="checkpoint names (baseline | trinomial) or paths")
    p.add_argument("--world", default="chicago", help=f"world (default chicago): {WORLD_HELP}")
    p.add_argument("--seed", type=int, default=0, help="world seed")
    p.add_argument("--difficulty", type=float, default=None)
    p.add_argument(
        "--capture-seed",
        type=int,
        default=None,
        help="draw the captures (sun, colour, season, cars) from this seed instead of the world "
        "seed: the same layout under another world's conditions",
    )
    p.add_argument(
        "--allow-train-world",
        action="store_true",
        help="evaluate a network in a world it was trained or validated on (refused by default)",
    )
    p.add_argument("--split", default="test", choices=["test", "val"])
    p.add_argument("--queries", type=int, default=500, help="queries of each kind (default 500)")
    p.add_argument("--query-seed", type=int, default=0)
    p.add_argument(
        "--database",
        default="split",
        choices=["split", "city"],
        help="split: the region's tiles; city: the whole grid",
    )
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    p.add_argument(
        "--camera",
        default=None,
        metavar="NAME",
        help="pose-aware checkpoints (wag train --camera): the queries' camera, e.g. fov90 or "
        "fov72 (default: the one the network was trained for); retrieval with heading",
    )
    p.add_argument(
        "--breakdown",
        action="store_true",
        help="also print mean own-tile and best-tile similarities and the share of far top-1 "
        "misses",
    )
    add_quiet_option(p, "no_progress")
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser(
        "eval-styles",
        description="Recall@k of checkpoints on the test region of every city style's unseen "
        "world (seed 0) and on Singapore: VIGOR's same-area cells (a style the network trained "
        "on) and cross-area cells (the others), positives and semi-positives "
        "(wag.studies.vigor_protocols); pose-aware checkpoints with limited-FOV views and "
        "heading.",
    )
    p.add_argument("ckpt", nargs="+", help="checkpoint names or paths")
    p.add_argument(
        "--worlds",
        default=None,
        metavar="A,B,...",
        help="the worlds (default: manhattan,seattle,sanfrancisco,chicago,singapore)",
    )
    p.add_argument("--queries", type=int, default=500, help="queries of each kind (default 500)")
    p.add_argument("--query-seed", type=int, default=0)
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    p.add_argument("--markdown", default=None, help="also write the table to this .md file")
    p.add_argument(
        "--camera",
        default=None,
        metavar="NAME",
        help="pose-aware checkpoints (wag train --camera): the queries' fixed pinhole camera, "
        "e.g. fov90 or fov72 (default: the one the networks were trained for); the table gains "
        "heading: R@1 over (tile, heading), heading error of the best match, own-bin share",
    )
    add_quiet_option(p, "no_progress")
    p.set_defaults(func=cmd_eval_styles)

    p = sub.add_parser("embed")
    p.add_argument("world", help=WORLD_HELP)
    p.add_argument("ckpt", help="checkpoint name (baseline | trinomial) or path")
    p.add_argument("--seed", type=int, default=0, help="world seed")
    p.add_argument("--difficulty", type=float, default=None)
    p.add_argument("--cache-dir", default=None, help="cache folder (default: under the data root)")
    p.add_argument("--batch", type=int, default=256)
    p.add_argument(
        "--route",
        default=None,
        help="embed this route's panoramas (C-1 | C-2 | C-3 | singapore) instead of the tiles",
    )
    p.add_argument(
        "--steps", type=int, default=None, help="with --route: only the first STEPS route points"
    )
    p.add_argument(
        "--out",
        default=None,
        help="write the tile database file here (TILES.npz: embeddings, grid, lat/lon frame, "
        "world, checkpoint sha256, map; what `wag localize --tiles` and wag.Localizer load); "
        "with --route, the (n, D) float32 route array instead (.npy, with a .json beside it)",
    )
    p.add_argument(
        "--no-map", action="store_true", help="with --out: do not store the map in the database"
    )
    add_quiet_option(p, "no_progress")
    from wag.distributed.cluster import add_ray_options

    add_ray_options(p, "embed the tiles with Ray Data, one network per actor (GPUs if any)")
    p.add_argument(
        "--workers", type=int, default=None, help="with --ray: actors (default one per CPU or GPU)"
    )
    p.set_defaults(func=cmd_embed)


def _load_conf(config: str, overrides: list[str]) -> tuple[str, dict]:
    from wag.config import merge, resolve
    from wag.nn.train import DEFAULTS, PRESETS, train_config, validate_train_config

    path = Path(config)
    if config in PRESETS:
        return config, train_config(config, parse_overrides(overrides))
    if path.suffix not in (".yaml", ".yml"):
        raise UserError(
            f"training config {config!r}: neither a preset ({', '.join(sorted(PRESETS))}) nor a "
            f"YAML file (.yaml, .yml)"
        )
    if not path.is_file():
        raise UserError(f"training config {config}: no such file")
    import yaml

    try:
        raw = load_yaml(path.read_text()) or {}
    except yaml.YAMLError as exc:
        why = " ".join(str(exc).split())  # one line, with the line and column
        raise UserError(f"training config {config}: not valid YAML ({why})") from None
    if not isinstance(raw, dict):
        raise UserError(f"training config {config}: must be a mapping {{preset: ..., <settings>}}")
    preset = raw.pop("preset", None)
    conf = resolve(DEFAULTS, PRESETS, preset, raw, kind="training preset", where=str(path))
    conf = merge(conf, parse_overrides(overrides), where="--set")  # then checked as a whole
    validate_train_config(conf)
    return (preset or path.stem), conf


def cmd_train(args: argparse.Namespace) -> int:
    from wag.nn.train import train

    if args.config is None and args.camera is None:
        raise UserError("wag train: name a preset or YAML file (or give --camera for pose)")
    config = args.config or "pose"
    data_sets = [f"data.source={args.data}"] if args.data else []
    if args.camera is not None:
        data_sets += [f"data.camera={args.camera}", "model.kind=pose"]
    data_sets += [f"data.root={args.root}"] if args.root else []
    data_sets += [f"data.protocol={args.protocol}"] if args.protocol else []
    if args.data == "vigor" and not args.root:
        raise UserError(
            "--data vigor needs --root PATH (the VIGOR folder holding <City>/ and splits/)"
        )
    if args.styles is None and (args.world_seeds or args.val_seeds):
        raise UserError("--world-seeds and --val-seeds need --styles (the styles they apply to)")
    if args.styles is not None:
        from wag.nn.train import style_world_sets

        if args.data not in (None, "world"):
            raise UserError("--styles is for the synthetic world (--data world), not --data vigor")
        data_sets += style_world_sets(args.styles, args.world_seeds, args.val_seeds)
    preset, conf = _load_conf(config, data_sets + list(args.overrides))
    run = preset if args.camera is None else f"{preset}-{args.camera}"
    out = Path(args.out) if args.out else Path("runs") / "train" / run
    check_writable_dir(out, "--out")
    if args.export:
        check_writable_file(args.export, "--export")
    if conf["data"]["source"] == "world":
        check_data_root()  # the pair cache
    t0 = time.perf_counter()
    final = train(conf, out, preset=preset, progress=not args.no_progress)
    print(f"trained {preset} in {time.perf_counter() - t0:.0f} s (this call): {final}")
    if args.export:
        from wag.io import atomic_path

        with atomic_path(args.export) as tmp:
            shutil.copyfile(final, tmp)
        print(f"exported {args.export}")
    return 0


def _load_world(spec: str, seed: int, difficulty: float | None, capture_seed: int | None = None):
    """The world named on the command line; a bad name or value is a :class:`UserError`."""
    from wag.world import load_world
    from wag.world.config import PRESETS

    if not spec.startswith(("real:", "vigor:")) and spec not in PRESETS:
        raise UserError(f"world {spec!r}: no such world; choose {WORLD_HELP}")
    if seed < 0:
        raise UserError(f"--seed {seed}: a world seed must be >= 0")
    if capture_seed is not None and capture_seed < 0:
        raise UserError(f"--capture-seed {capture_seed}: a seed must be >= 0")
    overrides = None if capture_seed is None else {"capture": {"seed": int(capture_seed)}}
    try:
        return load_world(spec, seed=seed, difficulty=difficulty, overrides=overrides)
    except ValueError as exc:
        if is_user_error(exc):
            raise
        raise UserError(f"world {spec!r}: {exc}") from None


def _labels(names: list[str]) -> list[str]:
    """Table labels for checkpoints ``names``: their stems, or as many trailing path parts as make
    them unique (``runs/a/final.pt`` and ``runs/b/final.pt`` -> ``a/final``, ``b/final``)."""
    split = [[*Path(n).parent.parts, Path(n).stem] for n in names]
    for k in range(1, max((len(p) for p in split), default=1) + 1):
        labels = ["/".join(p[-k:]) for p in split]
        if len(set(labels)) == len(labels):
            return labels
    return [f"{n}#{i + 1}" for i, n in enumerate(names)]  # the same checkpoint named twice


def cmd_eval(args: argparse.Namespace) -> int:
    from wag.nn.checkpoint import load_checkpoint
    from wag.nn.evaluate import evaluate_networks, miss_breakdown
    from wag.retrieval import format_table

    if args.queries < 1:
        raise UserError(f"--queries {args.queries}: must be at least 1 (queries of each kind)")
    if args.json:
        check_writable_file(args.json, "--json")
    models = {name: load_checkpoint(name) for name in args.ckpt}  # every one checked first
    if not args.world.startswith(("real:", "vigor:")):
        _check_unseen_world(models, args.world, args.seed, args.allow_train_world)
    world = _load_world(args.world, args.seed, args.difficulty, args.capture_seed)
    labels = _labels([str(n) for n in args.ckpt])
    if any(meta["model_config"].get("kind") == "pose" for _, meta in models.values()):
        return _eval_pose(args, models, world, labels)
    if args.camera is not None:
        raise UserError("--camera is for pose-aware checkpoints (trained with wag train --camera)")
    evaluated = evaluate_networks(
        world,
        {label: models[name][0] for name, label in zip(args.ckpt, labels, strict=True)},
        args.split,
        args.queries,
        args.query_seed,
        args.database,
        progress=not args.no_progress,
    )
    results = {label: res for label, (res, _) in evaluated.items()}
    breakdown = (
        {label: miss_breakdown(stats, world.grid) for label, (_, stats) in evaluated.items()}
        if args.breakdown
        else {}
    )
    print(
        f"world {world.version}, split {args.split}, database {args.database}, "
        f"{args.queries} queries of each kind (query seed {args.query_seed})"
    )
    print(format_table(results))
    if breakdown:
        _print_breakdown(breakdown)
    if args.json:
        from wag.io import write_json

        write_json(
            args.json,
            {
                n: {k: {**r.to_dict(), **breakdown.get(n, {}).get(k, {})} for k, r in by.items()}
                for n, by in results.items()
            },
        )
    return 0


def _eval_pose(args: argparse.Namespace, models: dict, world, labels: list[str]) -> int:
    """``wag eval-retrieval`` of pose-aware checkpoints: retrieval with heading
    (:func:`wag.nn.evaluate_pose.evaluate_pose_retrieval`), every network on the same views."""
    from wag.nn.evaluate_pose import evaluate_pose_retrieval, sample_pose_queries
    from wag.world.camera import Camera

    kinds = {meta["model_config"].get("kind", "siamese") for _, meta in models.values()}
    if kinds != {"pose"}:
        raise UserError("evaluate pose-aware and panorama checkpoints in separate calls")
    name = args.camera or next(iter(models.values()))[1].get("camera")
    try:
        camera = Camera.from_name(str(name))
    except ValueError as exc:
        raise UserError(f"--camera {name}: {exc}") from None
    if camera.kind != "pinhole" or camera.fov_range is not None:
        raise UserError(f"--camera {name}: name a fixed pinhole camera, e.g. fov90 or fov72")
    queries = sample_pose_queries(
        world,
        args.split,
        args.queries,
        args.query_seed,
        camera,
        world.tile_indices_of_split(args.split),
        progress=not args.no_progress,
    )
    results = {}
    for ckpt, label in zip(args.ckpt, labels, strict=True):
        results[label], _ = evaluate_pose_retrieval(
            world, models[ckpt][0], camera, args.split, args.queries, args.query_seed,
            args.database, queries=queries, progress=not args.no_progress,
        )  # fmt: skip
    print(
        f"world {world.version}, split {args.split}, database {args.database}, camera "
        f"{camera.name}, {args.queries} queries of each kind (query seed {args.query_seed})"
    )
    print(_pose_table(results))
    if args.json:
        from wag.io import write_json

        write_json(args.json, {"camera": camera.name, "networks": results})
    return 0


def _pose_table(results: dict) -> str:
    """One row per network and query kind: R@1 over (tile, heading), R@1 / R@5 over tiles (%),
    median heading errors (degrees) of the best match and of the own tile's best bin."""
    w = max([12, *(len(n) for n in results)])
    rows = [
        f"{'network':<{w}} {'queries':<14} {'R@1 pose':>8} {'R@1 tile':>8} {'R@5 tile':>8} "
        f"{'head err':>8} {'own err':>8}"
    ]
    for net, by in results.items():
        for kind, r in by.items():
            rows.append(
                f"{net:<{w}} {kind:<14} {100 * r['r1_pose']:8.1f} {100 * r['r1_tile']:8.1f} "
                f"{100 * r['r5_tile']:8.1f} {r['heading_err_med_deg']:8.1f} "
                f"{r['own_heading_err_med_deg']:8.1f}"
            )
    return "\n".join(rows)


def _check_unseen_world(models: dict, world: str, seed: int, allow_train_world: bool) -> None:
    """No network of ``models`` (name -> (model, meta)) was trained or validated in the world
    ``world`` seed ``seed``, unless ``--allow-train-world`` (a :class:`UserError` says which)."""
    from wag.nn.unseen import ALLOW_HINT, seen_world_message

    for name, (_, meta) in models.items():
        msg = seen_world_message(name, meta, world, seed)
        if msg is not None and not allow_train_world:
            raise UserError(f"{msg}; {ALLOW_HINT}")


def _print_breakdown(breakdown: dict) -> None:
    """The ``--breakdown`` table: per network and query kind, the mean similarity of the own and
    of the best tile and the share of top-1 misses far from the truth."""
    from wag.nn.evaluate import FAR_TILES

    w = max([12, *(len(n) for n in breakdown)])
    print(
        f"\n{'network':<{w}} {'queries':<14} {'sim own':>8} {'sim best':>8} "
        f"{f'misses >= {FAR_TILES} tiles':>18}"
    )
    for net, by in breakdown.items():
        for kind, b in by.items():
            print(
                f"{net:<{w}} {kind:<14} {b['sim_true']:8.3f} {b['sim_max']:8.3f} "
                f"{100 * b['far_miss_share']:17.1f}%"
            )


def cmd_eval_styles(args: argparse.Namespace) -> int:
    from wag.studies.vigor_protocols import PROTOCOL_WORLDS, style_retrieval, style_table_md
    from wag.world.config import PRESETS

    if args.queries < 1:
        raise UserError(f"--queries {args.queries}: must be at least 1 (queries of each kind)")
    worlds = PROTOCOL_WORLDS
    if args.worlds is not None:
        worlds = tuple(w.strip() for w in args.worlds.split(",") if w.strip())
        bad = [w for w in worlds if w not in PRESETS]
        if bad or not worlds:
            raise UserError(
                f"--worlds {args.worlds}: {bad or 'none named'}; choose from {sorted(PRESETS)}"
            )
    for option, path in (("--json", args.json), ("--markdown", args.markdown)):
        if path:
            check_writable_file(path, option)
    result = style_retrieval(
        [str(c) for c in args.ckpt],
        worlds,
        n_queries=args.queries,
        query_seed=args.query_seed,
        progress=not args.no_progress,
        labels=_labels([str(n) for n in args.ckpt]),
        camera=args.camera,
    )
    table = style_table_md(result)
    if "camera" in result:
        print(
            f"camera {result['camera']}, headings U[0, 360) against every tile's heading bins, "
            f"on each world's test region (seed 0), {args.queries} queries of each kind: R@1 "
            "over (tile, heading), R@1 / R@5 over tiles (%), the true tile's median rank "
            "(0 = first), the best match's median heading error (degrees), own bin: the share "
            "whose own tile's best bin is the true bin (%)"
        )
    else:
        print(
            f"R@1 / R@10 (%) / median rank (0 = first) on each world's test region (seed 0), "
            f"{args.queries} queries of each kind; bold: same-area (a style the network "
            "trained on)"
        )
    print(table)
    if args.json:
        from wag.io import write_json

        write_json(args.json, result)
    if args.markdown:
        from wag.io import write_text

        write_text(args.markdown, table)
    return 0


def cmd_embed(args: argparse.Namespace) -> int:
    from wag.distributed.cluster import ray_settings
    from wag.nn.checkpoint import load_checkpoint

    if args.batch < 1:
        raise UserError(f"--batch {args.batch}: must be at least 1")
    if args.workers is not None and (args.workers < 1 or not args.ray):
        raise UserError(f"--workers {args.workers}: a positive number, with --ray")
    ray = ray_settings(args)
    if ray is not None and (args.route is not None or args.out):
        raise UserError("--ray embeds the tile cache; drop --route/--out (run those without it)")
    if args.out:
        _check_embed_out(args)
    world = _load_world(args.world, args.seed, args.difficulty)
    model, meta = load_checkpoint(args.ckpt)
    if args.cache_dir:
        check_writable_dir(args.cache_dir, "--cache-dir")
    else:
        check_data_root()
    if args.route is not None:
        return _embed_route(args, world, model)
    if args.out:
        return _embed_database(args, world)
    return _embed_tile_cache(args, world, model, ray)


def _check_embed_out(args: argparse.Namespace) -> None:
    """``--out`` can be written, is an ``.npz`` for a tile database, and comes without
    ``--cache-dir``."""
    check_writable_file(args.out, "--out")
    if args.route is None and Path(args.out).suffix != ".npz":
        raise UserError(f"--out {args.out}: a tile database is an .npz file, e.g. tiles.npz")
    if args.cache_dir:
        raise UserError(
            "--out and --cache-dir: a tile database is built through the experiments' "
            "cache under the data root; drop --cache-dir"
        )


def _embed_tile_cache(args: argparse.Namespace, world, model, ray: dict | None) -> int:
    """``wag embed WORLD CKPT [--cache-dir DIR] [--ray]``: every tile embedded into a cache
    folder of its own, or the experiments' tile cache (which ``wag run`` and ``wag localize``
    then reuse); prints the facts of the embeddings as JSON."""
    from wag.nn.embed import embed_tiles

    size = model.config.aerial_px
    runner = None
    if ray is not None:
        from wag.distributed.tiles import tile_runners

        runner = tile_runners(
            ray["address"], ray["num_cpus"], args.workers, args.batch, timeout_s=ray["timeout_s"]
        )
    t0 = time.perf_counter()
    if args.cache_dir:  # one cache folder of its own
        folder = Path(args.cache_dir)
        emb, _ = embed_tiles(
            world,
            model,
            size_px=size,
            cache_dir=folder,
            progress=not args.no_progress,
            batch=args.batch,
            runner=None if runner is None else runner(world, str(args.ckpt), model),
        )
    else:  # the experiments' tile database, which wag run and wag localize then reuse
        from wag.tiles.cache import tile_embeddings, tile_embeddings_folder

        folder = tile_embeddings_folder(world, model, size)
        emb = tile_embeddings(world, {str(args.ckpt): model}, size, not args.no_progress, runner)[
            str(args.ckpt)
        ]
    info = {
        "tiles": int(emb.shape[0]),
        "dim": int(emb.shape[1]),
        "seconds": round(time.perf_counter() - t0, 1),
        "cache": str(folder),
        "embeddings_sha256": hashlib.sha256(emb.tobytes()).hexdigest(),
        "ray": ray is not None,
    }
    print(json.dumps(info, indent=1))
    return 0


def _embed_route(args: argparse.Namespace, world, model) -> int:
    """``wag embed WORLD CKPT --route NAME``: the route's panoramas, rendered and embedded through
    the experiments' caches (so ``wag run`` reuses them), optionally written to ``--out``."""
    from wag.io import save_npy, write_json
    from wag.nn.embed import model_identity
    from wag.tiles.cache import route_embeddings

    try:
        route = world.route(args.route)
    except (KeyError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    n_all = len(route.xy)
    if args.steps is not None and args.steps < 1:
        print(f"error: --steps must be at least 1; got {args.steps}", file=sys.stderr)
        return 2
    n = n_all if args.steps is None else min(int(args.steps), n_all)
    size = tuple(int(v) for v in model.config.pano_hw)
    ident = model_identity(model)
    t0 = time.perf_counter()
    q = route_embeddings(world, route, model, n, None, progress=not args.no_progress)
    emb, folder = q.embeddings, q.folder
    info = {
        "route": route.name,
        "points": int(n),
        "route_points": int(n_all),
        "dim": int(emb.shape[1]),
        "dtype": "float32",
        "world_version": str(world.version),
        "pano_hw": list(size),
        **ident,
        "seconds": round(time.perf_counter() - t0, 1),
        "cache": str(folder),
    }
    if args.out:
        out = Path(args.out)
        save_npy(out, emb)
        write_json(out.with_suffix(".json"), {k: v for k, v in info.items() if k != "seconds"})
        info["out"] = str(out)
    print(json.dumps(info, indent=1))
    return 0


def _embed_database(args: argparse.Namespace, world) -> int:
    """``wag embed WORLD CKPT --out TILES.npz``: the tile database file
    (:mod:`wag.tiles.database`), through the experiments' tile cache (so ``wag run``
    reuses it and both hold the same numbers)."""
    from wag.tiles.build import build_tile_database

    t0 = time.perf_counter()
    db = build_tile_database(
        world, str(args.ckpt), args.out, progress=not args.no_progress, with_map=not args.no_map
    )
    info = {
        "out": str(args.out),
        "format": f"{db.meta['format']} v{db.meta['format_version']}",
        "tiles": db.meta["n_tiles"],
        "dim": db.meta["dim"],
        "grid": db.meta["grid"],
        "world": db.meta["world"]["name"],
        "checkpoint_sha256": db.checkpoint_sha256,
        "map": db.map_png is not None,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(info, indent=1))
    return 0
