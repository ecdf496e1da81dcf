"""End-to-end latency of one :meth:`wag.localizer.Localizer.step` at Chicago scale, per stage.

Usage::

    .venv/bin/python benchmarks/bench_localize.py            # ~2-3 minutes on 2 cores
    .venv/bin/python benchmarks/bench_localize.py --quick    # fewer repetitions
    .venv/bin/python benchmarks/bench_localize.py --json out.json

The scene: 65,536 tiles (the Chicago grid) of random unit embeddings (D = 128, float32), 100,000
particles, and a camera panorama of 2048 x 1024 pixels stored as a JPEG (quality 90), heading
37 degrees. Per stage, medians over repetitions interleaved round-robin (so a neighbour on the
shared cores slows every stage alike), wall time and the calling thread's CPU time
(``time.thread_time``, which a preemption does not inflate; torch's own worker threads are not
in it, so it is quoted for single-threaded stages):

1. decode: the JPEG to RGB, in full and at the DCT scale the network needs (PIL ``draft``);
2. prepare: roll north-up and shrink to the network's input (32 x 128; 128 x 512 for VGG16);
3. embed: the ground branch, shipped ``trinomial`` (small backbone) and a VGG16 with random
   weights (``ModelConfig(backbone="vgg16", pano_hw=(128, 512))``), 1 and 2 torch threads;
4. similarity: one GEMV over the database, float32 and int8, against the memory read bound (a
   torch sum over as many bytes);
5. filter: the 100,000-particle step (predict, weight, estimate, resample), beside the obvious
   numpy step (``benchmarks/bench_filter.py``'s reference) in the same run;
6. callbacks: the metrics collector and the record copies a Localizer's filter runs, and the
   estimate (covariance, mass within a tile);
7. Rerun logging: what :class:`wag.rerun_log.RerunLogger` costs the stepping thread (its worker
   thread encodes meanwhile), and its whole cost in the caller's thread (``background=False``).

Then whole ``Localizer.step`` calls on decoded panoramas (stages 2-6, and with the logger).
Nothing is asserted; the goal (under 50 ms a step without logging, 25 x faster than the paper's
similarity step alone, 1.28 s) is printed beside the measurements.
"""

from __future__ import annotations

import argparse
import io
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import report
import torch
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_filter import interleaved, obvious_step  # noqa: E402  (a sibling script)

from wag.filter import GaussianModel, MotionModel, ParticleFilter  # noqa: E402
from wag.geo import CHICAGO  # noqa: E402
from wag.localizer import Localizer, Prior  # noqa: E402
from wag.localizer.estimate import make_estimate  # noqa: E402
from wag.localizer.panorama import prepare_panorama  # noqa: E402
from wag.nn import ModelConfig, SiameseNet, load_checkpoint  # noqa: E402
from wag.nn.embed import embed_panoramas  # noqa: E402
from wag.system.presets import PAPER_SIMILARITY_S_PER_STEP_CHICAGO, make_config  # noqa: E402
from wag.tiles.database import TileDatabase, database_meta  # noqa: E402
from wag.tiles.similarity import TileEmbeddings  # noqa: E402

GOAL_MS = 50.0
CAMERA_HW = (1024, 2048)
HEADING_DEG = 37.0
VGG_HW = (128, 512)
#: The whole-step variants: torch threads and logging.
WHOLE = ("1 thread", "1 thread, Rerun logging", "2 threads")


def camera_jpeg(rng: np.random.Generator) -> bytes:
    """A 2048 x 1024 stand-in camera panorama (smooth colour field, sky, texture) as JPEG."""
    h, w = CAMERA_HW
    coarse = rng.integers(40, 220, size=(h // 64, w // 64, 3)).astype(np.float32)
    img = np.asarray(
        Image.fromarray(coarse.astype(np.uint8)).resize((w, h), Image.Resampling.BILINEAR)
    ).astype(np.int16)
    img[: h // 3] = (150, 190, 230)
    img += rng.integers(-10, 11, size=(h, w, 1), dtype=np.int16)
    buf = io.BytesIO()
    Image.fromarray(np.clip(img, 0, 255).astype(np.uint8)).save(buf, format="JPEG", quality=90)
    return buf.getvalue()


def decode(data: bytes, at_least_hw: tuple[int, int] | None) -> np.ndarray:
    with Image.open(io.BytesIO(data)) as im:
        if at_least_hw is not None:
            im.draft("RGB", (at_least_hw[1], at_least_hw[0]))
        return np.array(im.convert("RGB"))


def threads(n: int, f: Callable[[], object]) -> Callable[[], object]:
    def g() -> object:
        torch.set_num_threads(n)
        return f()

    return g


def database(e: np.ndarray, hw: tuple[int, int]) -> TileDatabase:
    grid = CHICAGO.grid
    config = ModelConfig(pano_hw=hw).to_dict()
    meta = database_meta(grid, CHICAGO.frame, {"name": "bench"}, {"sha256": "-"}, config, e)
    return TileDatabase(e, grid, CHICAGO.frame, meta)


@dataclass
class Inputs:
    """The scene: random unit tile embeddings, the camera JPEG decoded in full and drafted, the
    networks with their prepared inputs, the two databases, a query and arrays of as many bytes
    as each database (the read bound)."""

    e: np.ndarray
    jpeg: bytes
    full: np.ndarray
    drafted: np.ndarray
    hw: tuple[int, int]
    small_model: SiameseNet
    models: dict[str, tuple[SiameseNet, torch.Tensor]]
    f32: TileEmbeddings
    i8: TileEmbeddings
    q: np.ndarray
    read_arr: dict[int, torch.Tensor]


@dataclass
class Filters:
    """The filter stages' timed calls (5 and 6 above), and what later steps reuse: the Localizer's
    filter, its last record (``held["rec"]``), the odometry, the similarities and the start."""

    fns: dict[str, Callable[[], object]]
    held: dict
    loc_pf: ParticleFilter
    u: np.ndarray
    sims: np.ndarray
    start: np.ndarray


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--n-particles", type=int, default=100_000)
    ap.add_argument("--no-vgg", action="store_true", help="skip the VGG16 backbone")
    ap.add_argument("--json", help="also write the results to this JSON file")
    return ap


def make_inputs(rng: np.random.Generator, with_vgg: bool) -> Inputs:
    """The embeddings and the JPEG (in that order from ``rng``), the shipped ``trinomial``
    network and, with ``with_vgg``, a VGG16 of random weights (torch seed 0)."""
    e = rng.standard_normal((CHICAGO.grid.n_tiles, 128)).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    jpeg = camera_jpeg(rng)
    full = decode(jpeg, None)
    small_model, _ = load_checkpoint("trinomial", device="cpu")
    hw = tuple(small_model.config.pano_hw)
    drafted = decode(jpeg, hw)
    x_small = prepare_panorama(drafted, hw, HEADING_DEG)[None]
    models = {"small": (small_model, x_small)}
    if with_vgg:
        torch.manual_seed(0)
        vgg = SiameseNet(ModelConfig(backbone="vgg16", pano_hw=VGG_HW)).eval()
        models["vgg16"] = (vgg, prepare_panorama(decode(jpeg, VGG_HW), VGG_HW, HEADING_DEG)[None])
    f32 = TileEmbeddings(e, "float32")
    i8 = TileEmbeddings(e, "int8")
    q = torch.from_numpy(e[12345] * 0.6 + e[54321] * 0.8)
    q = (q / q.norm()).numpy().astype(np.float32)
    read_arr = {nb: torch.ones(nb // 4) for nb in {f32.nbytes, i8.nbytes}}
    return Inputs(e, jpeg, full, drafted, hw, small_model, models, f32, i8, q, read_arr)


def filter_functions(inp: Inputs, n: int) -> Filters:
    """The filter step alone, the step a Localizer's filter runs (metrics, record copies; run
    once here so that an estimate has a record) and the obvious numpy step."""
    grid, e = CHICAGO.grid, inp.e
    sims = inp.f32.similarities(np.stack([inp.q, e[7], e[4242], e[30000]]))
    pf = ParticleFilter(
        grid,
        GaussianModel(0.1),
        MotionModel(0.02),
        n_particles=n,
        rng=np.random.default_rng(0),
        compute_metrics=False,
        copy_records=False,
    )
    loc_pf = ParticleFilter(
        grid, GaussianModel(0.1), MotionModel(0.02), n_particles=n, rng=np.random.default_rng(0)
    )  # what a Localizer runs
    start = np.array([7000.0, 8000.0])
    pf.init_gaussian(start, 2970.0)
    loc_pf.init_gaussian(start, 2970.0)
    k = [0]
    u = np.array([180.0, 160.0])
    obv_state = {"p": pf.particles_xy.astype(np.float64)}
    rng_obv = np.random.default_rng(1)
    held: dict = {}

    def step_pf() -> None:
        pf.step(u * (-1) ** k[0], sims[k[0] % 4])
        k[0] += 1

    def step_loc_pf() -> None:
        held["rec"] = loc_pf.step(u * (-1) ** k[0], sims[k[0] % 4], truth_xy=start)

    def obvious() -> None:
        obv_state["p"], _, _ = obvious_step(
            obv_state["p"], u * (-1) ** k[0], sims[k[0] % 4], grid, 0.1, rng_obv
        )

    step_loc_pf()
    fns = {
        "filter step": step_pf,
        "filter+metrics+copy": step_loc_pf,
        "obvious numpy step": obvious,
    }
    return Filters(fns, held, loc_pf, u, sims, start)


def stage_functions(inp: Inputs, filters: Filters) -> dict[str, Callable[[], object]]:
    """Every stage's timed call, in the round-robin's order: decode, prepare, the filter's,
    the estimate, then per thread count the networks, the similarities and the plain reads."""
    jpeg, hw, drafted, full = inp.jpeg, inp.hw, inp.drafted, inp.full
    held = filters.held
    fns: dict[str, Callable[[], object]] = {
        "decode full": lambda: decode(jpeg, None),
        "decode draft": lambda: decode(jpeg, hw),
        "prepare": lambda: prepare_panorama(drafted, hw, HEADING_DEG),
        "prepare from full": lambda: prepare_panorama(full, hw, HEADING_DEG),
        **filters.fns,
        "estimate": lambda: make_estimate(held["rec"], CHICAGO.grid.tile_m, CHICAGO.frame),
    }
    f32, i8, q = inp.f32, inp.i8, inp.q
    for th in (1, 2):
        for name, (m, x) in inp.models.items():
            fns[f"embed {name}@{th}"] = threads(th, lambda m=m, x=x: embed_panoramas(m, x))
        fns[f"similarity f32@{th}"] = threads(th, lambda: f32.similarity(q))
        fns[f"similarity int8@{th}"] = threads(th, lambda: i8.similarity(q))
        for nb, arr in inp.read_arr.items():
            fns[f"read {nb}@{th}"] = threads(th, lambda arr=arr: arr.sum())
    return fns


def best(ms: dict[str, float], stage: str) -> tuple[float, str]:
    """The faster of a stage's 1- and 2-thread medians, and which it was."""
    t1, t2 = ms[f"{stage}@1"], ms[f"{stage}@2"]
    return (t1, "1 thread") if t1 <= t2 else (t2, "2 threads")


def stage_rows(ms: dict[str, float], cms: dict[str, float]) -> list[tuple[str, float, float, str]]:
    """The per-stage table's rows: name, wall ms, thread CPU ms, which thread count."""
    sim, sim_note = best(ms, "similarity f32")
    emb, emb_note = best(ms, "embed small")
    return [
        ("decode (JPEG at the DCT scale needed)", ms["decode draft"], cms["decode draft"], ""),
        ("prepare (roll north-up, shrink)", ms["prepare"], cms["prepare"], ""),
        ("embed, small backbone", emb, cms["embed small@1"], emb_note),
        ("similarity, float32", sim, cms["similarity f32@1"], sim_note),
        ("filter step", ms["filter step"], cms["filter step"], ""),
        (
            "metrics + record copies",
            ms["filter+metrics+copy"] - ms["filter step"],
            cms["filter+metrics+copy"] - cms["filter step"],
            "",
        ),
        ("estimate (cov, mass within a tile)", ms["estimate"], cms["estimate"], ""),
    ]


def print_stages(stages: list, log_ms: dict[str, float]) -> None:
    """The per-stage table, its total against the goal, and the logging rows."""
    total = sum(s[1] for s in stages)
    total_cpu = sum(s[2] for s in stages)
    print("\n## per stage (median ms; CPU = the calling thread's)")
    print(f"{'stage':<40}{'wall':>9}{'CPU':>9}")
    for name, w, c, note in stages:
        print(f"{name:<40}{w:9.2f}{c:9.2f}  {note}")
    print(
        f"{'total without logging':<40}{total:9.2f}{total_cpu:9.2f}  "
        f"(goal < {GOAL_MS:.0f} ms; {1e3 * PAPER_SIMILARITY_S_PER_STEP_CHICAGO / total:.0f} x "
        "faster than the paper's similarity step alone)"
    )
    print(f"{'Rerun logging, stepping thread':<40}{log_ms['background']:9.2f}")
    print(f"{'Rerun logging, all in one thread':<40}{log_ms['foreground']:9.2f}")


def print_variants(inp: Inputs, ms: dict[str, float], cms: dict[str, float]) -> None:
    """The other variants: full decode, each network's threads, the similarities against their
    read bounds, the filter step against the obvious one."""
    f32, i8 = inp.f32, inp.i8
    sim, _ = best(ms, "similarity f32")
    bound = min(ms[f"read {f32.nbytes}@1"], ms[f"read {f32.nbytes}@2"])
    i8t, _ = best(ms, "similarity int8")
    bound8 = min(ms[f"read {i8.nbytes}@1"], ms[f"read {i8.nbytes}@2"])
    print("\n## other variants (median ms)")
    print(
        f"decode in full {ms['decode full']:.2f}; prepare from the full image "
        f"{ms['prepare from full']:.2f}"
    )
    for name in inp.models:
        print(
            f"embed {name}: 1 thread {ms[f'embed {name}@1']:.2f}, 2 threads "
            f"{ms[f'embed {name}@2']:.2f} (thread CPU {cms[f'embed {name}@1']:.2f})"
        )
    print(
        f"similarity float32 {sim:.3f} ms = {sim / bound:.2f} x the read bound ({bound:.3f} ms,"
        f" {f32.nbytes / bound / 1e6:.1f} GB/s); int8 ({i8.kernel}) {i8t:.3f} ms = "
        f"{i8t / bound8:.2f} x its bound"
    )
    ratio = ms["obvious numpy step"] / ms["filter step"]
    print(
        f"filter step {ms['filter step']:.2f} ms (CPU {cms['filter step']:.2f}); obvious numpy "
        f"step {ms['obvious numpy step']:.2f} ms: {ratio:.1f} x (targets: < 6 ms, >= 5 x)"
    )


def print_whole(whole: dict) -> None:
    """The whole ``Localizer.step`` rows: wall, process CPU and the step's own stage times."""
    print(f"\n## whole Localizer.step (median ms over {whole['n']} steps, decoded panorama in)")
    for key in WHOLE:
        w = whole[key]
        print(
            f"{key:<25} wall {w['wall_ms']:7.2f}   process CPU {w['cpu_ms']:7.2f}   "
            + "  ".join(f"{k} {v:.2f}" for k, v in w["stages_ms"].items())
        )


def print_vgg(ms: dict[str, float], total: float) -> None:
    """What a step costs with the VGG16 backbone instead of the small one."""
    vgg, vnote = best(ms, "embed vgg16")
    rest = total - best(ms, "embed small")[0]
    print(
        f"\nVGG16 backbone ({VGG_HW[0]} x {VGG_HW[1]} input): embed {vgg:.1f} ms ({vnote}) "
        f"-> about {rest + vgg:.1f} ms a step without logging"
    )


def main() -> None:
    args = build_parser().parse_args()
    reps = 10 if args.quick else 30
    n = args.n_particles
    grid = CHICAGO.grid
    rng = np.random.default_rng(0)
    load0 = os.getloadavg()[0]
    print(
        f"# bench_localize: {grid.n_tiles} tiles x D=128, {n} particles, camera {CAMERA_HW[1]}x"
        f"{CAMERA_HW[0]} JPEG, torch {torch.__version__}, numpy {np.__version__}, "
        f"{os.cpu_count()} CPUs ({platform.processor() or platform.machine()}), "
        f"load average {load0:.2f}"
    )
    inp = make_inputs(rng, not args.no_vgg)
    filters = filter_functions(inp, n)
    wall, cpu = interleaved(stage_functions(inp, filters), reps)
    torch.set_num_threads(2)
    ms = {k: 1e3 * v for k, v in wall.items()}
    cms = {k: 1e3 * v for k, v in cpu.items()}
    rec = filters.held["rec"]
    log_ms = rerun_costs(rec, filters.loc_pf, filters.u, filters.sims, filters.start, reps)
    whole = whole_steps(inp.e, inp.small_model, inp.drafted, reps, n)
    stages = stage_rows(ms, cms)
    total = sum(s[1] for s in stages)
    print_stages(stages, log_ms)
    print_variants(inp, ms, cms)
    print_whole(whole)
    if "vgg16" in inp.models:
        print_vgg(ms, total)
    publish(inp, ms, stages, log_ms, whole, args, reps)
    load1 = os.getloadavg()[0]
    print(
        f"\n(load average {load0:.2f} at the start, {load1:.2f} at the end; 2 shared cores: "
        "compare stages side by side, not across runs)"
    )
    if args.json:
        from wag.io import write_json

        write_json(
            args.json,
            {
                "wall_ms": ms,
                "thread_cpu_ms": cms,
                "stages": stages,
                "total_ms": total,
                "rerun_ms": log_ms,
                "whole": whole,
                "load_average": [load0, load1],
            },
        )


def stage_table(stages: list, log_ms: dict[str, float]) -> report.Table:
    """Per stage, the total against the goal, and the logging rows."""
    total = sum(s[1] for s in stages)
    x = 1e3 * PAPER_SIMILARITY_S_PER_STEP_CHICAGO / total
    rows = [[name, w, c, note] for name, w, c, note in stages]
    rows += [
        [
            "total without logging",
            total,
            sum(s[2] for s in stages),
            f"goal < {GOAL_MS:.0f} ms; {x:.0f} x faster than the paper's similarity step",
        ],
        ["Rerun logging, stepping thread", log_ms["background"], None, "its worker encodes"],
        ["Rerun logging, all in one thread", log_ms["foreground"], None, ""],
    ]
    return report.table(
        ["stage", "wall (ms)", "thread CPU (ms)", "note"],
        rows,
        "One step per stage (the faster of 1 and 2 torch threads where the note says):",
    )


def variant_table(inp: Inputs, ms: dict[str, float]) -> report.Table:
    """The other variants of print_variants, one row each."""
    f32, i8 = inp.f32, inp.i8
    sim, _ = best(ms, "similarity f32")
    bound = min(ms[f"read {f32.nbytes}@1"], ms[f"read {f32.nbytes}@2"])
    i8t, _ = best(ms, "similarity int8")
    bound8 = min(ms[f"read {i8.nbytes}@1"], ms[f"read {i8.nbytes}@2"])
    rows = [
        ["decode in full", ms["decode full"], ""],
        ["prepare from the full image", ms["prepare from full"], ""],
    ]
    for name in inp.models:
        rows += [
            [f"embed {name}, 1 thread", ms[f"embed {name}@1"], ""],
            [f"embed {name}, 2 threads", ms[f"embed {name}@2"], ""],
        ]
    rows += [
        ["similarity float32", sim, f"{sim / bound:.2f} x the read bound"],
        [f"similarity int8 ({i8.kernel})", i8t, f"{i8t / bound8:.2f} x its read bound"],
        ["filter step", ms["filter step"], "target < 6 ms"],
        [
            "obvious numpy step",
            ms["obvious numpy step"],
            f"{ms['obvious numpy step'] / ms['filter step']:.1f} x ours (target >= 5 x)",
        ],
    ]
    vgg = "; VGG16: random weights, 128 x 512 input" if "vgg16" in inp.models else ""
    return report.table(
        ["variant", "wall (ms)", "note"], rows, f"Other variants (small backbone: shipped{vgg}):"
    )


def whole_table(whole: dict) -> report.Table:
    """The whole ``Localizer.step`` rows."""
    keys = list(whole[WHOLE[0]]["stages_ms"])
    rows = [
        [
            key,
            whole[key]["wall_ms"],
            whole[key]["cpu_ms"],
            *(whole[key]["stages_ms"][k] for k in keys),
        ]
        for key in WHOLE
    ]
    return report.table(
        ["Localizer.step", "wall (ms)", "process CPU (ms)", *(f"{k} (ms)" for k in keys)],
        rows,
        f"Whole `Localizer.step` calls on a decoded panorama (median of {whole['n']} steps):",
    )


def publish(inp, ms, stages, log_ms, whole, args: argparse.Namespace, reps: int) -> None:
    """The ``localize`` section of docs/benchmarks.md."""
    tables = [stage_table(stages, log_ms), variant_table(inp, ms), whole_table(whole)]
    notes = []
    if "vgg16" in inp.models:
        vgg, vnote = best(ms, "embed vgg16")
        step = sum(s[1] for s in stages) - best(ms, "embed small")[0] + vgg
        notes.append(
            f"With the VGG16 backbone: embedding {vgg:.1f} ms ({vnote}), about {step:.1f} ms "
            "a step without logging."
        )
    report.publish_tables(
        "localize",
        tables,
        state=f"Warm: {CHICAGO.grid.n_tiles:,} random unit embeddings (D = 128) in memory, "
        f"{args.n_particles:,} particles, a {CAMERA_HW[1]} x {CAMERA_HW[0]} JPEG panorama.",
        repeats=f"{report.medians(reps, 'repetitions')}, interleaved round-robin across stages.",
        notes=notes,
        quick=args.quick,
    )


def rerun_costs(rec, pf, u, sims, start, reps: int) -> dict[str, float]:
    """Median ms a :class:`RerunLogger` adds to a step: in the stepping thread (background
    worker) and with everything in the caller's thread."""
    from wag.rerun_log import RerunLogger

    out = {}
    pano = np.zeros((32, 128, 3), np.uint8)
    view = np.zeros((256, 512, 3), np.uint8)
    for key, background in (("background", True), ("foreground", False)):
        with tempfile.TemporaryDirectory() as tmp:
            logger = RerunLogger(Path(tmp) / "b.rrd", background=background)
            logger.start({"experiment": "bench", "system": "wag", "seed": 0, "grid": CHICAGO.grid})
            times = []
            for t in range(reps):
                rec.step = t
                rec.extra = {"panorama": pano, "panorama_view": view}
                t0 = time.perf_counter()
                logger.step(rec)
                times.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            logger.close(None)
            tail = time.perf_counter() - t0
        # what close() still sends (the worker's backlog, the last batch) is spread over the steps
        out[key] = 1e3 * (float(np.median(times)) + tail / reps)
    return out


def whole_steps(e: np.ndarray, model, image: np.ndarray, reps: int, n: int) -> dict:
    """``Localizer.step(panorama=...)`` end to end, without and with a Rerun logger."""
    from wag.rerun_log import RerunLogger

    conf = make_config("chicago-c1", "wag", {"n_particles": n})
    out: dict = {"n": reps}
    for key in WHOLE:
        torch.set_num_threads(2 if "2 threads" in key else 1)
        with tempfile.TemporaryDirectory() as tmp:
            sinks = [RerunLogger(Path(tmp) / "w.rrd")] if "Rerun" in key else []
            loc = Localizer(
                database(e, tuple(model.config.pano_hw)),
                model,
                conf,
                GaussianModel(0.1),
                np.random.default_rng(0),
                Prior.gaussian((7000.0, 8000.0), 2970.0),
                sinks,
                {"experiment": "bench", "system": "wag", "seed": 0},
            )
            walls, cpus, stages = [], [], []
            for t in range(reps + 2):
                odo = (180.0, 160.0) if t % 2 else (-180.0, -160.0)
                c0, t0 = time.process_time(), time.perf_counter()
                est = loc.step(image, odo, HEADING_DEG)
                if t >= 2:  # warm-up
                    walls.append(time.perf_counter() - t0)
                    cpus.append(time.process_time() - c0)
                    stages.append(est.timing_s)
            loc.close()
        out[key] = {
            "wall_ms": 1e3 * float(np.median(walls)),
            "cpu_ms": 1e3 * float(np.median(cpus)),
            "stages_ms": {k: 1e3 * float(np.median([s[k] for s in stages])) for k in stages[0]},
        }
    torch.set_num_threads(2)
    return out


if __name__ == "__main__":
    main()
