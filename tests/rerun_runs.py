"""A short real particle-filter run logged to a Rerun recording (helpers, not tests).

:func:`real_run` runs a :class:`wag.filter.ParticleFilter` on a synthetic similarity field
peaking at the truth's tile along :func:`synthetic_route`, with :class:`wag.rerun_log.RerunLogger`
as its callback; the constants are the run's grid, particle count, steps and subsample.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wag.filter import GaussianModel, MotionModel, ParticleFilter
from wag.geo import TileGrid
from wag.rerun_log import RerunLogger

GRID = TileGrid((1000.0, -500.0), 60.0, 24, 32)  # 1.44 x 1.92 km, not at the origin
N_PARTICLES = 3000
N_STEPS = 20
SUBSAMPLE = 1000


def synthetic_route(n_steps: int = N_STEPS, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A path across the grid: ``(T, 2)`` truth and ``(T - 1, 2)`` exact odometry, metres."""
    x0, y0, x1, y1 = GRID.bounds
    t = np.linspace(0.0, 1.0, n_steps)
    truth = np.stack(
        [x0 + (0.2 + 0.6 * t) * (x1 - x0), y0 + (0.3 + 0.4 * np.sin(3 * t)) * (y1 - y0)], axis=1
    )
    return truth, np.diff(truth, axis=0)


def similarity_field(truth_xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``(n_tiles,)`` float32 cosine-like similarity peaking at the truth's tile, plus noise."""
    d2 = np.sum((GRID.all_centers_xy() - truth_xy) ** 2, axis=1)
    return (
        0.9 * np.exp(-d2 / (2 * (1.5 * GRID.tile_m) ** 2))
        + 0.05 * rng.standard_normal(GRID.n_tiles)
    ).astype(np.float32)


def map_image(width_px: int = 320, height_px: int = 240) -> np.ndarray:
    """``(H, W, 3)`` uint8 checkerboard with an east-west red ramp and a north-south green ramp."""
    v, u = np.mgrid[0:height_px, 0:width_px]
    img = np.stack(
        [u * 255 // width_px, v * 255 // height_px, np.full_like(u, 90)], axis=-1
    ).astype(np.uint8)
    img[((u // 20 + v // 20) % 2) == 0] //= 2
    return img


def real_run(
    path: Path,
    *,
    fail_at: int | None = None,
    seed: int = 0,
    n_steps: int = N_STEPS,
    map_img: np.ndarray | None = None,
    recovery=None,
    **logger_kwargs,
):
    """A short real ParticleFilter run on a synthetic similarity field, logged to ``path``.
    Returns the filter's full records; ``fail_at`` raises inside the run at that step."""
    truth, odometry = synthetic_route(n_steps)
    rng = np.random.default_rng(seed)
    sims = [similarity_field(t, np.random.default_rng([seed, k])) for k, t in enumerate(truth)]

    def similarity(t: int) -> np.ndarray:
        if t == fail_at:
            raise RuntimeError(f"injected failure at step {t}")
        return sims[t]

    panoramas = [
        {
            "panorama": np.full((32, 128, 3), 10 * k, dtype=np.uint8),
            "panorama_view": np.full((128, 512, 3), 200 - 5 * k, dtype=np.uint8),
        }
        for k in range(n_steps)
    ]
    logger = RerunLogger(path, subsample=logger_kwargs.pop("subsample", SUBSAMPLE), **logger_kwargs)
    pf = ParticleFilter(
        GRID,
        GaussianModel(sigma=0.1),
        MotionModel(noise_frac=0.02),
        n_particles=N_PARTICLES,
        rng=rng,
        callbacks=[logger],
        recovery=recovery,
    )
    pf.init_gaussian(truth[0] + np.array([200.0, -150.0]), 400.0)
    meta = {
        "experiment": "unit",
        "system": "wag",
        "seed": seed,
        "config": {"filter": {"n": N_PARTICLES}},
        "grid": GRID,
        "map_image": (lambda: map_img if map_img is not None else map_image()),
        "tile_m": GRID.tile_m,
    }
    return pf.run(odometry, similarity, truth, keep="full", extras=panoramas, meta=meta), truth
