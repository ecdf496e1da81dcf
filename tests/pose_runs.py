"""The small synthetic pose scenario the pose run-stage tests share (helpers, not tests): a
database of one random unit vector per (tile, heading bin) on :data:`synthetic_runs.GRID`, a loop
of 100 m steps with three right turns, and at each step the true (tile, bin) cell's vector plus
noise as the query, so a run's results can be checked against the scenario's truth."""

from __future__ import annotations

import numpy as np
from synthetic_runs import GRID

from wag.experiments import RunInputs
from wag.filter.measurement import GaussianModel
from wag.tiles.similarity import TileEmbeddings

K = 8
DIM = 24
N_STEPS = 30


def pose_route() -> tuple[np.ndarray, np.ndarray]:
    """A loop of 100 m steps with three right turns, inside :data:`GRID`, and its heading
    (degrees clockwise from north, the direction of travel)."""
    turns = np.zeros(N_STEPS)
    turns[[8, 15, 22]] = 90.0
    heading = np.mod(45.0 + np.cumsum(turns), 360.0)
    th = np.radians(heading)
    steps = np.c_[np.sin(th), np.cos(th)] * 100.0
    xy = np.cumsum(np.r_[[[300.0, 700.0]], steps[:-1]], axis=0)
    return xy, heading


def pose_inputs(conf: dict) -> RunInputs:
    """The scenario's run inputs (``conf`` unused: the runner's ``prepare``)."""
    rng = np.random.default_rng(99)
    e = rng.standard_normal((GRID.n_tiles * K, DIM)).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    xy, heading = pose_route()
    tile = GRID.index_of_xy(xy)
    assert np.all(tile >= 0)
    cell = tile * K + np.floor(heading * K / 360.0 + 0.5).astype(np.int64) % K
    q = e[cell] + 0.3 * rng.standard_normal((N_STEPS, DIM)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return RunInputs(
        GRID,
        xy,
        TileEmbeddings(e),
        q,
        GaussianModel(0.1),
        provenance={"synthetic": True},
        truth_heading_deg=heading,
    )
