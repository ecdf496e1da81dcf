"""A synthetic route written as a recorded drive (``wag world export-drive ROUTE DIR``), so that
anyone can try ``wag localize`` with no data of their own.

The drive holds what the experiment of that route (:data:`wag.system.presets.EXPERIMENTS`:
``C-1`` of ``chicago`` is ``chicago-c1``) sees for a seed: the route's panoramas, rendered
through the experiments' cache (the very pixels ``wag run`` embeds), the odometry as
``wag run`` draws it (:func:`wag.world.odometry` with
``scenario_rng(experiment, seed, "odometry")``), the truth (``lat,lon`` through the world's
frame, and ``true_x_m,true_y_m`` exactly), and in ``drive.json`` the experiment, the seed and
its initial distribution (:func:`wag.experiments.runner.initial_distribution`), so that
``wag localize`` reproduces ``wag run EXPERIMENT --seeds SEED``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from wag.errors import UserError
from wag.experiments.runner import initial_distribution
from wag.localizer.drive import Drive, read_drive, write_drive
from wag.memory import too_big
from wag.nn.checkpoint import checkpoint_for
from wag.system.presets import EXPERIMENTS, make_config
from wag.system.seeding import rng_for, scenario_rng
from wag.tiles.cache import CHUNK, route_panoramas
from wag.world import odometry
from wag.world.world import world_for

#: Bytes a panorama pixel costs while the renderer draws it (measured with tracemalloc: about
#: 300 at 64 x 256 to 256 x 1024 pixels), rounded up.
RENDER_BYTES_PER_PIXEL = 320


def export_bytes(n: int, size: tuple[int, int]) -> int:
    """The memory an export of ``n`` panoramas of ``size`` ``(H, W)`` needs, bytes: one being
    rendered, and all of them kept (uint8 RGB) with a chunk's copy as they are stacked."""
    h, w = (int(v) for v in size)
    return h * w * (RENDER_BYTES_PER_PIXEL + 3 * (int(n) + CHUNK))


def _driven() -> dict[tuple[str, str], str]:
    """``(world preset, route) -> experiment`` of every route an experiment drives (the first
    experiment of each: C-1's is ``chicago-c1``, not ``chicago-c1-global``)."""
    out: dict[tuple[str, str], str] = {}
    for e in EXPERIMENTS:
        conf = make_config(e, "wag")
        out.setdefault((conf["world"]["preset"], conf["route"]), e)
    return out


def _choices(driven: dict[tuple[str, str], str]) -> str:
    return ", ".join(f"{r} (--world {w})" for w, r in sorted(driven, key=lambda p: (p[1], p[0])))


def world_of(route: str) -> str:
    """The world preset whose experiment drives ``route``, when exactly one does."""
    driven = _driven()
    worlds = sorted({w for w, r in driven if r == route})
    if len(worlds) == 1:
        return worlds[0]
    if not worlds:
        raise UserError(
            f"route {route!r}: no experiment drives it; choose one of {_choices(driven)}"
        )
    raise UserError(f"route {route!r} is in the worlds {worlds}; name one with --world")


def experiment_of(world: str, route: str) -> str:
    """The experiment preset that drives ``route`` in world preset ``world``."""
    driven = _driven()
    if (world, route) in driven:
        return driven[world, route]
    raise UserError(
        f"route {route!r} of world {world!r}: no experiment drives it; choose one of "
        + _choices(driven)
    )


def export_route_drive(
    folder: str | Path,
    route: str,
    world: str | None = None,
    seed: int = 0,
    world_seed: int = 0,
    steps: int | None = None,
    size: tuple[int, int] | None = None,
    checkpoint: str = "trinomial",
    heading: str = "north",
    progress: bool = True,
) -> Drive:
    """Write ``route`` of the synthetic ``world`` as a drive in ``folder`` (module doc).

    Args:
        world: the route's world preset (default: the one world an experiment drives it in).
        seed: the experiment's seed (odometry noise, initial offset).
        world_seed: the world seed (0: the experiment's default world).
        steps: only the first ``steps`` route points (as ``wag run --set max_steps=...``).
        size: ``(H, W)`` of the panoramas (default: ``checkpoint``'s input size).
        heading: ``"north"`` (north-aligned panoramas) or ``"random"``: each panorama rolled by
            a seeded random whole number of columns, its ``heading_deg`` written beside it (the
            localiser rolls it back exactly).
    """
    world = world or world_of(route)
    experiment = experiment_of(world, route)
    over: dict[str, Any] = {"world": {"seed": int(world_seed)}}
    if steps is not None:
        over["max_steps"] = int(steps)
    conf = make_config(experiment, "wag", over)
    w = world_for(world, int(world_seed))
    r = w.route(route)
    n = len(r.xy) if steps is None else min(int(steps), len(r.xy))
    hw = tuple(size) if size is not None else tuple(checkpoint_for(checkpoint)[0].config.pano_hw)
    why = too_big(export_bytes(n, hw))
    if why:
        raise UserError(
            f"--size {hw[0]}x{hw[1]} for {n} panoramas {why}; choose a smaller size, e.g. "
            "64x256, or fewer --steps"
        )
    panos = route_panoramas(w, r, hw, conf["embedding"]["panorama_capture"], n, progress)
    truth = np.asarray(r.xy, dtype=np.float64)[:n]
    noise = float(conf["odometry_noise_frac"])
    odo = np.asarray(odometry(truth, noise, scenario_rng(experiment, seed, "odometry")))
    panos, heading_deg = _headed(panos, heading, experiment, seed, n, hw[1])
    meta = {
        "experiment": experiment,
        "seed": int(seed),
        "world": {"preset": world, "seed": int(world_seed), "version": str(w.version)},
        "route": route,
        "n_steps": n,
        "pano_hw": list(hw),
        "odometry_noise_frac": noise,
        "prior": _prior(conf, truth[0], seed),
        "frame": {"lat0_deg": w.frame.lat0_deg, "lon0_deg": w.frame.lon0_deg},
    }
    latlon = w.frame.latlon_of_xy(truth)
    write_drive(folder, panos, odo, latlon, truth, heading_deg, meta)
    return read_drive(folder)


def _headed(
    panos: list[np.ndarray], heading: str, experiment: str, seed: int, n: int, width: int
) -> tuple[list[np.ndarray], np.ndarray | None]:
    """The panoramas as the drive holds them, with their headings: north-aligned (``None``), or
    (``"random"``) each rolled by a seeded random whole number of columns."""
    if heading == "random":
        cols = rng_for("drive-heading", experiment, int(seed)).integers(0, width, n)
        panos = [np.roll(p, -int(c), axis=1) for p, c in zip(panos, cols, strict=True)]
        return panos, cols * (360.0 / width)
    if heading != "north":
        raise UserError(f"--heading {heading!r}: choose north or random")
    return panos, None


def _prior(conf: dict[str, Any], start_xy: np.ndarray, seed: int) -> dict[str, Any]:
    """The experiment's initial distribution for ``seed``, as ``drive.json`` holds it."""
    init = initial_distribution(conf, start_xy, seed)
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in init.items()}
