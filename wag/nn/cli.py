"""``wag train CONFIG``, ``wag eval-retrieval CKPT`` and ``wag embed WORLD CKPT``."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from wag.config import ConfigError, parse_overrides


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train", help="train the Siamese network (presets: baseline, trinomial, tiny)"
    )
    p.add_argument(
        "config",
        help="preset name (baseline | trinomial | tiny) or a YAML file {preset: ..., <overrides>}",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a configuration value, e.g. --set optim.epochs=5 (repeatable)",
    )
    p.add_argument(
        "--out", default=None, help="run folder (default: runs/train/<preset>); rerun to resume"
    )
    p.add_argument("--export", default=None, help="copy final.pt here when training is complete")
    p.add_argument(
        "--data",
        default=None,
        choices=["world", "vigor"],
        help="training data source (default: the preset's, the synthetic world); vigor needs --root",
    )
    p.add_argument(
        "--root", default=None, help="dataset folder for --data vigor (holds <City>/ and splits/)"
    )
    p.add_argument(
        "--protocol", default=None, choices=["same", "cross"], help="VIGOR protocol (default same)"
    )
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser(
        "eval-retrieval", help="recall@k of a checkpoint on positive and semi-positive queries"
    )
    p.add_argument("ckpt", nargs="+", help="checkpoint names (baseline | trinomial) or paths")
    p.add_argument("--world", default="chicago", help="world preset (default chicago)")
    p.add_argument("--seed", type=int, default=0, help="world seed")
    p.add_argument("--difficulty", type=float, default=None)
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
        "--breakdown",
        action="store_true",
        help="also print mean own-tile and best-tile similarities and the share of far top-1 misses",
    )
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser(
        "embed",
        help="embed every tile of a world's grid, or a route's panoramas (cached, resumable)",
    )
    p.add_argument("world", help="world preset (chicago | singapore)")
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
        help="with --route: also write the (n, D) float32 array here (.npy, with a .json beside it)",
    )
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_embed)


def _load_conf(config: str, overrides: list[str]) -> tuple[str, dict]:
    from wag.config import merge
    from wag.nn.train import PRESETS, train_config

    path = Path(config)
    if config in PRESETS:
        return config, train_config(config, parse_overrides(overrides))
    if path.suffix in (".yaml", ".yml") and path.is_file():
        import yaml

        raw = yaml.safe_load(path.read_text()) or {}
        preset = raw.pop("preset", None)
        conf = train_config(preset, raw)
        return (preset or path.stem), merge(conf, parse_overrides(overrides), where="--set")
    raise ConfigError(
        f"training config {config!r} is neither a preset ({sorted(PRESETS)}) nor a YAML file"
    )


def cmd_train(args: argparse.Namespace) -> int:
    from wag.nn.checkpoint import CheckpointError
    from wag.nn.train import train

    data_sets = [f"data.source={args.data}"] if args.data else []
    data_sets += [f"data.root={args.root}"] if args.root else []
    data_sets += [f"data.protocol={args.protocol}"] if args.protocol else []
    if args.data == "vigor" and not args.root:
        print(
            "error: --data vigor needs --root PATH (the VIGOR folder holding <City>/ and splits/)",
            file=sys.stderr,
        )
        return 2
    try:
        preset, conf = _load_conf(args.config, data_sets + list(args.overrides))
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / "train" / preset
    t0 = time.perf_counter()
    try:
        final = train(conf, out, preset=preset, progress=not args.no_progress)
    except (CheckpointError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"trained {preset} in {time.perf_counter() - t0:.0f} s (this call): {final}")
    if args.export:
        Path(args.export).parent.mkdir(parents=True, exist_ok=True)
        from wag.io import atomic_path

        with atomic_path(args.export) as tmp:
            shutil.copyfile(final, tmp)
        print(f"exported {args.export}")
    return 0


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
    from wag.nn.checkpoint import CheckpointError, load_checkpoint
    from wag.nn.evaluate import FAR_TILES, evaluate_retrieval, miss_breakdown, sample_queries
    from wag.retrieval import format_table
    from wag.world import load_world

    world = load_world(args.world, seed=args.seed, difficulty=args.difficulty)
    results, queries, breakdown = {}, {}, {}
    for name, label in zip(args.ckpt, _labels([str(n) for n in args.ckpt]), strict=True):
        try:
            model, meta = load_checkpoint(name)
        except CheckpointError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        key = tuple(model.config.pano_hw)
        if key not in queries:
            queries[key] = sample_queries(
                world,
                args.split,
                args.queries,
                args.query_seed,
                key,
                world.tile_indices_of_split(args.split),
                progress=not args.no_progress,
            )
        res, stats = evaluate_retrieval(
            world,
            model,
            args.split,
            args.queries,
            args.query_seed,
            args.database,
            progress=not args.no_progress,
            queries=queries[key],
        )
        results[label] = res
        if args.breakdown:
            breakdown[label] = miss_breakdown(stats, world.grid)
    print(
        f"world {world.version}, split {args.split}, database {args.database}, "
        f"{args.queries} queries of each kind (query seed {args.query_seed})"
    )
    print(format_table(results))
    if breakdown:
        w = max([12, *(len(n) for n in breakdown)])
        print(
            f"\n{'network':<{w}} {'queries':<14} {'sim own':>8} {'sim best':>8} {f'misses >= {FAR_TILES} tiles':>18}"
        )
        for net, by in breakdown.items():
            for kind, b in by.items():
                print(
                    f"{net:<{w}} {kind:<14} {b['sim_true']:8.3f} {b['sim_max']:8.3f} {100 * b['far_miss_share']:17.1f}%"
                )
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


def cmd_embed(args: argparse.Namespace) -> int:
    from wag.nn.checkpoint import CheckpointError, load_checkpoint
    from wag.nn.embed import EmbeddingCacheError, default_cache_dir, embed_tiles
    from wag.world import load_world

    try:
        model, meta = load_checkpoint(args.ckpt)
    except CheckpointError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    world = load_world(args.world, seed=args.seed, difficulty=args.difficulty)
    if args.route is not None:
        return _embed_route(args, world, model)
    size = model.config.aerial_px
    folder = Path(args.cache_dir) if args.cache_dir else default_cache_dir(world, model, size)
    t0 = time.perf_counter()
    try:
        emb, emeta = embed_tiles(
            world,
            model,
            size_px=size,
            cache_dir=folder,
            progress=not args.no_progress,
            batch=args.batch,
        )
    except EmbeddingCacheError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(
        json.dumps(
            {
                "tiles": int(emb.shape[0]),
                "dim": int(emb.shape[1]),
                "seconds": round(time.perf_counter() - t0, 1),
                "cache": str(folder),
            },
            indent=1,
        )
    )
    return 0


def _embed_route(args: argparse.Namespace, world, model) -> int:
    """``wag embed WORLD CKPT --route NAME``: the route's panoramas, rendered and embedded through
    the experiments' caches (so ``wag run`` reuses them), optionally written to ``--out``."""
    from wag.experiments.inputs import route_embeddings
    from wag.io import save_npy, write_json
    from wag.nn.embed import model_identity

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
