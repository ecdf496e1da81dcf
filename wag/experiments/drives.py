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

With ``camera`` (``--camera fov90``), the drive is that of the route's limited-field-of-view
experiment (``chicago-c1-fov90``): the camera's views facing the direction of travel plus its
mounting yaw (:func:`wag.tiles.cache.route_views`, the pixels ``wag run`` embeds), the body-frame
odometry a pose filter gets (:func:`wag.world.routes.body_odometry` of the true camera headings,
``camera.yaw_noise_deg``, the same seeded stream), and the true headings; ``drive.json`` names the
camera (format 2, :mod:`wag.localizer.drive`).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from wag.errors import UserError
from wag.experiments.inputs import camera_heading
from wag.experiments.runner import initial_distribution
from wag.localizer.drive import Drive, read_drive, write_drive
from wag.memory import too_big
from wag.nn.checkpoint import checkpoint_for
from wag.system.presets import EXPERIMENTS, make_config
from wag.system.seeding import rng_for, scenario_rng
from wag.tiles.cache import CHUNK, route_panoramas, route_views
from wag.world import Camera, body_odometry, odometry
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


def experiment_of(world: str, route: str, camera: str | None = None) -> str:
    """The experiment preset that drives ``route`` in world preset ``world`` (with ``camera``:
    the one that drives it with that camera, ``chicago-c1-fov90``)."""
    driven = _driven()
    if (world, route) not in driven:
        raise UserError(
            f"route {route!r} of world {world!r}: no experiment drives it; choose one of "
            + _choices(driven)
        )
    if camera is None:
        return driven[world, route]
    named = sorted(
        e
        for e in EXPERIMENTS
        if (c := make_config(e, "wag")).get("camera", {}).get("name") == camera
        and (c["world"]["preset"], c["route"]) == (world, route)
    )
    if not named:
        cams = sorted(
            {c["camera"]["name"] for e in EXPERIMENTS if "camera" in (c := make_config(e, "wag"))}
        )
        raise UserError(
            f"--camera {camera}: no experiment drives route {route!r} of {world!r} with it; "
            f"the camera experiments use {', '.join(cams) or 'none'}"
        )
    return named[0]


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
    camera: str | None = None,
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
        camera: a pinhole camera name (``"fov90"``): the route's camera experiment's views,
            body-frame odometry and true headings (module doc); ``size`` defaults to the
            camera's (32 x 32).
    """
    world = world or world_of(route)
    experiment = experiment_of(world, route, camera)
    if camera is not None:
        return _export_camera_drive(
            folder, world, route, experiment, seed, world_seed, steps, size, progress
        )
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


def _export_camera_drive(
    folder: str | Path,
    world: str,
    route: str,
    experiment: str,
    seed: int,
    world_seed: int,
    steps: int | None,
    size: tuple[int, int] | None,
    progress: bool,
) -> Drive:
    """:func:`export_route_drive` with a camera: what a pose filter of ``wag run EXPERIMENT``
    sees (module doc). The heading prior is the localiser's to choose (uniform by default)."""
    over: dict[str, Any] = {"world": {"seed": int(world_seed)}}
    if steps is not None:
        over["max_steps"] = int(steps)
    conf = make_config(experiment, "wag", over)  # the route, camera and noise; any system
    w = world_for(world, int(world_seed))
    r = w.route(route)
    n = len(r.xy) if steps is None else min(int(steps), len(r.xy))
    cam = Camera.from_name(conf["camera"]["name"], None if size is None else tuple(size))
    cam = replace(cam, mount_yaw_deg=float(conf["camera"]["mount_yaw_deg"]))
    why = too_big(export_bytes(n, cam.size))
    if why:
        raise UserError(f"--size {cam.size[0]}x{cam.size[1]} for {n} views {why}; fewer --steps")
    capture = conf["embedding"]["panorama_capture"]
    views = route_views(w, r, cam, r.heading_deg, capture, n, progress)
    truth = np.asarray(r.xy, dtype=np.float64)[:n]
    true_heading = camera_heading(conf, r)[:n]
    noise, yaw = (
        float(conf["odometry_noise_frac"]),
        float(conf["camera"]["yaw_noise_deg"]),
    )
    odo = body_odometry(truth, true_heading, noise, yaw, scenario_rng(experiment, seed, "odometry"))
    meta = {
        "experiment": experiment,
        "seed": int(seed),
        "world": {"preset": world, "seed": int(world_seed), "version": str(w.version)},
        "route": route,
        "n_steps": n,
        "odometry_noise_frac": noise,
        "yaw_noise_deg": yaw,
        "prior": _prior(conf, truth[0], seed),
        "frame": {"lat0_deg": w.frame.lat0_deg, "lon0_deg": w.frame.lon0_deg},
    }
    latlon = w.frame.latlon_of_xy(truth)
    write_drive(
        folder,
        list(views),
        None,
        latlon,
        truth,
        meta=meta,
        odometry_body=odo,
        true_heading_deg=true_heading,
        camera=cam,
    )
    return read_drive(folder)
