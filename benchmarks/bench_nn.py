"""Benchmark of the Siamese network: tile-database embedding and training-step throughput.

    .venv/bin/python benchmarks/bench_nn.py [--ckpt baseline] [--full] [--repeats 3]

* Embedding: render + embed blocks of ``--block`` Chicago tiles (median of ``--repeats``),
  extrapolated to all 65,536 tiles; ``--full`` also embeds the whole grid once (no cache).
  Target: under 3 minutes on 2 cores, rendering included.
* Training: median seconds per optimizer step on pre-rendered batches, printed as samples per
  second, for a baseline batch (positive aerial images only) and a trinomial batch (positive and
  semi-positive aerial images).

Prints a small table and writes ``runs/benchmarks/nn.json``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import report
import torch


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--ckpt", default="baseline")
    ap.add_argument("--block", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--full", action="store_true", help="also embed all 65,536 tiles once")
    ap.add_argument("--out", default="runs/benchmarks/nn.json")
    return ap


def embedding_times(world, model, args: argparse.Namespace, rng: np.random.Generator) -> dict:
    """Render and embed separately and together, on ``--repeats`` blocks of contiguous rows
    (medians), extrapolated to the whole grid; with ``--full`` the whole grid once."""
    from wag.nn.embed import embed_aerial_images, embed_tiles

    px = model.config.aerial_px
    n_all = world.grid.n_tiles
    starts = rng.integers(0, n_all - args.block, size=args.repeats)
    blocks = [np.arange(s, s + args.block) for s in starts]
    images = {}

    def render(k):
        images[k] = np.concatenate(
            [im for _, im in world.iter_tiles(size_px=px, indices=blocks[k], batch=256)]
        )

    t_render = statistics.median(
        [_median_time(lambda k=k: render(k), 1) for k in range(args.repeats)]
    )
    t_embed = _median_time(lambda: embed_aerial_images(model, images[0], 256), args.repeats)
    it = iter(range(args.repeats))
    t_both = _median_time(
        lambda: embed_tiles(
            world, model, px, cache_dir=False, progress=False, indices=blocks[next(it)]
        ),
        args.repeats,
    )
    scale = n_all / args.block
    out = {
        "render_s_per_block": t_render,
        "embed_s_per_block": t_embed,
        "render_embed_s_per_block": t_both,
        "tiles_per_s": args.block / t_both,
        "extrapolated_all_tiles_s": t_both * scale,
    }
    if args.full:
        t0 = time.perf_counter()
        embed_tiles(world, model, px, cache_dir=False, progress=True)
        out["full_all_tiles_s"] = time.perf_counter() - t0
    return out


def training_times(world, model, conf: dict, steps: int) -> dict:
    """Median seconds per optimizer step on one pre-rendered batch, a baseline (binomial) and a
    trinomial one, with one AdamW optimizer."""
    from wag.nn.batches import collate
    from wag.nn.losses import pair_labels
    from wag.nn.train import make_loss

    ds = world.pair_dataset(
        "train",
        2 * conf["optim"]["batch_size"],
        aerial_px=model.config.aerial_px,
        pano_size=model.config.pano_hw,
        seed=99,
    )
    samples = [ds[k] for k in range(conf["optim"]["batch_size"])]
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    out = {}
    for name, with_semi in (("baseline", False), ("trinomial", True)):
        loss_fn = make_loss({**conf["loss"], "name": "trinomial" if with_semi else "binomial"})
        batch = collate(samples, with_semi, np.random.default_rng(0))
        labels = pair_labels(batch.size, with_semi)

        def step(batch=batch, labels=labels, loss_fn=loss_fn):
            eg, ea = model(batch.ground, batch.aerial)
            loss = loss_fn(eg @ ea.T, labels)
            opt.zero_grad()
            loss.backward()
            opt.step()

        step()  # warm-up
        t = _median_time(step, steps)
        out[f"train_{name}_samples_per_s"] = batch.size / t
        out[f"train_{name}_s_per_step"] = t
    return out


def print_report(out: dict, args: argparse.Namespace, n_all: int, batch_size: int) -> None:
    """The embedding lines, then the training lines."""
    print(
        f"embedding ({args.threads} threads, block of {args.block} tiles, "
        f"median of {args.repeats}):"
    )
    print(
        f"  render {out['render_s_per_block']:.2f} s, embed {out['embed_s_per_block']:.2f} s, "
        f"render+embed {out['render_embed_s_per_block']:.2f} s = {out['tiles_per_s']:.0f} tiles/s"
    )
    print(
        f"  all {n_all} tiles: {out['extrapolated_all_tiles_s']:.0f} s extrapolated "
        "(target < 180 s)"
        + (f", {out['full_all_tiles_s']:.0f} s measured" if "full_all_tiles_s" in out else "")
    )
    print(f"training step, batch {batch_size} (median of {args.steps}):")
    for name in ("baseline", "trinomial"):
        print(
            f"  {name}: {out[f'train_{name}_samples_per_s']:.0f} samples/s "
            f"({out[f'train_{name}_s_per_step']:.3f} s/step)"
        )


def main(argv: list[str] | None = None) -> int:
    from wag.io import write_json
    from wag.nn import load_checkpoint
    from wag.nn.train import train_config
    from wag.world import load_world

    args = build_parser().parse_args(argv)
    torch.set_num_threads(args.threads)
    model, meta = load_checkpoint(args.ckpt, device="cpu")
    world = load_world("chicago", seed=0)
    rng = np.random.default_rng(0)
    out: dict = {"threads": args.threads, "checkpoint": meta["sha256"][:16], "block": args.block}
    out.update(embedding_times(world, model, args, rng))
    conf = train_config("baseline")
    out.update(training_times(world, model, conf, args.steps))
    print_report(out, args, world.grid.n_tiles, conf["optim"]["batch_size"])
    write_json(args.out, out)
    publish(out, args, world.grid.n_tiles, conf["optim"]["batch_size"])
    return 0


def publish(out: dict, args: argparse.Namespace, n_all: int, batch_size: int) -> None:
    """The ``nn`` section of docs/benchmarks.md: embedding, then training throughput."""
    emb = [
        ["render a block", f"{out['render_s_per_block']:.2f} s", ""],
        ["embed a block", f"{out['embed_s_per_block']:.2f} s", ""],
        [
            "render + embed a block",
            f"{out['render_embed_s_per_block']:.2f} s",
            f"{out['tiles_per_s']:.0f} tiles/s",
        ],
        [
            f"all {n_all:,} tiles, extrapolated",
            f"{out['extrapolated_all_tiles_s']:.0f} s",
            "< 180 s",
        ],
    ]
    if "full_all_tiles_s" in out:
        emb.append(
            [f"all {n_all:,} tiles, measured", f"{out['full_all_tiles_s']:.0f} s", "< 180 s"]
        )
    train = [
        [
            name,
            f"{out[f'train_{name}_s_per_step']:.3f} s",
            f"{out[f'train_{name}_samples_per_s']:.0f}",
        ]
        for name in ("baseline", "trinomial")
    ]
    report.publish_tables(
        "nn",
        [
            report.table(
                ["embedding", "time", "rate or target"],
                emb,
                f"Chicago tiles rendered and embedded by `{args.ckpt}`, no cache, blocks of "
                f"{args.block:,} tiles, {args.threads} torch threads:",
            ),
            report.table(
                ["training batch", "time per step", "samples/s"],
                train,
                f"One optimiser step on a pre-rendered batch of {batch_size} pairs "
                "(trinomial: with semi-positives):",
            ),
        ],
        state="Cold: every block is rendered afresh (no cache).",
        repeats=f"{report.medians(args.repeats, 'blocks')}; "
        f"{report.medians(args.steps, 'training steps').lower()}.",
        quick=not args.full,
    )


if __name__ == "__main__":
    raise SystemExit(main())
