"""Quick mode's stand-in for the network: a synthetic similarity on the real grid and route.

:func:`synthetic_prepare` makes random unit tile embeddings and queries near the true tile's
embedding, so the tests exercise the whole filter and experiment stage in seconds;
:func:`synthetic_fingerprint` is what identifies those inputs in a run's configuration hash.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Embedding size, query noise and correlation length (tiles) of the synthetic similarity.
SYNTH_DIM, SYNTH_NOISE, SYNTH_CELL_TILES = 32, 0.1, 8
#: Heading bins of a pose system's synthetic database, and how far apart a tile's bins are (the
#: weight of each bin's own random direction against the tile's embedding).
SYNTH_BINS, SYNTH_BIN_SPREAD = 16, 0.8


def synthetic_fingerprint(conf: dict[str, Any]) -> dict[str, Any]:
    """What identifies :func:`synthetic_prepare`'s inputs: its settings and the world's version."""
    from wag.world.world import world_for

    world = world_for(conf["world"]["preset"], conf["world"]["seed"])
    return {
        "synthetic": [SYNTH_DIM, SYNTH_NOISE, SYNTH_CELL_TILES]
        + ([SYNTH_BINS, SYNTH_BIN_SPREAD] if conf["system"].get("filter") == "pose" else []),
        "world_version": str(world.version),
    }


def synthetic_tiles(grid: Any, rng: np.random.Generator) -> np.ndarray:
    """``(n_tiles, SYNTH_DIM)`` float32 unit tile embeddings: a smooth random field over the grid
    (bilinear upsampling of a coarse seeded field, one coarse cell per :data:`SYNTH_CELL_TILES`
    tiles) plus a little per-tile noise, so similarity falls off with distance as between real
    neighbouring tiles."""
    from scipy.ndimage import zoom

    coarse = rng.standard_normal(
        (-(-grid.rows // SYNTH_CELL_TILES) + 1, -(-grid.cols // SYNTH_CELL_TILES) + 1, SYNTH_DIM)
    )
    field = zoom(
        coarse, (grid.rows / (coarse.shape[0] - 1), grid.cols / (coarse.shape[1] - 1), 1), order=1
    )
    e = (
        field[: grid.rows, : grid.cols].reshape(grid.n_tiles, SYNTH_DIM)
        + rng.normal(0.0, 0.3, (grid.n_tiles, SYNTH_DIM))
    ).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    return e


def synthetic_queries(e: np.ndarray, own: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``(T, SYNTH_DIM)`` float32 unit queries: the embedding of the tile the truth stands in
    (``own``, flat indices) plus Gaussian noise (:data:`SYNTH_NOISE` per axis), renormalised."""
    q = e[own] + rng.normal(0.0, SYNTH_NOISE, (len(own), SYNTH_DIM)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q


def synthetic_model(measurement: dict[str, Any], true_similarity: np.ndarray) -> Any:
    """The measurement model of a system's ``measurement`` settings: none (dead reckoning), its
    Gaussian sigma (the paper's 0.1 for a network's own ``"fit"``), or an exponential model whose
    beta is fitted on the true-tile distances of ``true_similarity`` (``(T,)`` cosine similarities
    of each query to its own tile)."""
    from wag.filter.measurement import (
        ExponentialModel,
        GaussianModel,
        NoMeasurement,
        euclidean_from_cosine,
        fit_exponential_beta,
    )

    if measurement["kind"] == "none":  # dead reckoning (system odometry)
        return NoMeasurement()
    if measurement["kind"] == "gaussian":  # a network's own fit ("fit") has no network here
        sigma = measurement["sigma"]
        return GaussianModel(sigma=0.1 if sigma == "fit" else float(sigma))
    return ExponentialModel(beta=fit_exponential_beta(euclidean_from_cosine(true_similarity)))


def synthetic_pose_tiles(e: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``(n_tiles * SYNTH_BINS, SYNTH_DIM)`` float32 unit rows ``tile * K + k``: each tile's
    embedding moved towards a random direction of its own per heading bin
    (:data:`SYNTH_BIN_SPREAD`), so that the bins of one tile are alike but distinguishable."""
    n = len(e) * SYNTH_BINS
    out = np.repeat(e, SYNTH_BINS, axis=0)
    out += (
        SYNTH_BIN_SPREAD
        * rng.standard_normal((n, SYNTH_DIM), dtype=np.float32)
        / np.sqrt(np.float32(SYNTH_DIM))
    )
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out


def synthetic_prepare(conf: dict[str, Any]) -> Any:
    """Quick-mode inputs: the real grid and route, a synthetic tile database
    (:func:`synthetic_tiles`; per heading bin for a pose system, :func:`synthetic_pose_tiles`)
    and queries (:func:`synthetic_queries`), the system's measurement model
    (:func:`synthetic_model`; the exponential model's beta fitted on the resulting true-tile
    distances), in a camera experiment the camera's true headings, and in a kidnap experiment
    the kidnapped drive and the positions its odometry integrates."""
    from wag.experiments.inputs import camera_heading
    from wag.experiments.loop import RunInputs
    from wag.system.seeding import rng_for
    from wag.tiles.similarity import TileEmbeddings
    from wag.world.world import world_for

    world = world_for(conf["world"]["preset"], conf["world"]["seed"])
    grid = world.grid
    route, reported, facts = world.route(conf["route"]), None, {}
    if conf.get("kidnap"):  # the kidnapped drive (wag.world.kidnap), as prepare_inputs makes it
        from wag.world.kidnap import kidnapped

        kidnap = kidnapped(world, route, **conf["kidnap"])
        route, reported = kidnap.route, kidnap.reported_xy
        facts = {"kidnap": kidnap.facts()}
    truth = np.asarray(route.xy, dtype=np.float64)
    heading = camera_heading(conf, route)
    rng = rng_for("synthetic-similarity", conf["world"]["preset"], conf["route"])
    e = synthetic_tiles(grid, rng)
    own = grid.index_of_xy(truth)
    if conf["system"].get("filter") == "pose":
        e = synthetic_pose_tiles(e, rng)
        own = (
            own * SYNTH_BINS + np.floor(heading * SYNTH_BINS / 360.0 + 0.5).astype(int) % SYNTH_BINS
        )
    q = synthetic_queries(e, own, rng)
    model = synthetic_model(conf["system"]["measurement"], np.sum(q * e[own], axis=1))
    return RunInputs(
        grid=grid,
        truth_xy=truth,
        tiles=TileEmbeddings(e),
        queries=q.astype(np.float32),
        measurement=model,
        provenance={
            "synthetic_similarity": {
                "dim": SYNTH_DIM,
                "noise": SYNTH_NOISE,
                "cell_tiles": SYNTH_CELL_TILES,
            },
            **facts,
        },
        truth_heading_deg=heading,
        reported_xy=reported,
    )
