"""Retrieval with heading on the synthetic world, for the pose-aware network (:mod:`wag.nn.pose`).

Queries are the street locations of :func:`wag.nn.evaluate.query_locations` (positives, then
semi-positives, in ``split``), each seen by a limited-field-of-view camera facing a heading drawn
uniformly from the seed (``world.render_view``: the world's own ray caster). The database is
every tile of the split (or the city) at ``K`` heading bins: ``(n_tiles, K)`` similarities per
query, C order ``tile * K + k`` as in the pose-aware tile database. The figures
(:func:`wag.nn.pose_data.summarize_pose`): R@1 over (tile, heading), R@1 and R@5 over tiles,
the median heading error of the best match and of the true tile's best bin (ReWAG,
arXiv 2308.07432, reports retrieval and heading the same way).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from wag.geo import POSITIVE, SEMI_POSITIVE
from wag.nn.evaluate import query_locations
from wag.nn.model import to_input
from wag.nn.pose import PoseNet
from wag.nn.pose_data import pose_query_arrays, summarize_pose

KINDS = {"positive": POSITIVE, "semi_positive": SEMI_POSITIVE}


@dataclass(frozen=True)
class PoseQueries:
    """Query locations, headings and their limited-FOV images.

    Attributes:
        xy: ``(Q, 2)`` float64 metres.
        kind: ``(Q,)`` int8 :data:`wag.geo.POSITIVE` or :data:`wag.geo.SEMI_POSITIVE`.
        tile: ``(Q,)`` int64 flat index of the tile each query stands in.
        heading_deg: ``(Q,)`` float64 camera headings, degrees clockwise from north.
        images: ``(Q, H, W, 3)`` uint8 camera images.
        camera: the camera's name.
    """

    xy: np.ndarray
    kind: np.ndarray
    tile: np.ndarray
    heading_deg: np.ndarray
    images: np.ndarray
    camera: str


def sample_pose_queries(
    world,
    split: str,
    n_per_kind: int,
    seed: int,
    camera: Any,
    allowed_tiles: np.ndarray | None = None,
    capture: int | None = None,
    progress: bool = True,
) -> PoseQueries:
    """``n_per_kind`` positive and semi-positive queries (the locations of
    :func:`wag.nn.evaluate.sample_queries`), each rendered by ``camera``
    (:class:`wag.world.camera.Camera`) at a heading ``U[0, 360)`` drawn from ``seed``."""
    xy, kind = query_locations(world, split, n_per_kind, seed, allowed_tiles)
    heading = np.random.default_rng([seed, 2828]).uniform(0.0, 360.0, len(xy))
    kw = {} if capture is None else {"capture": capture}
    images = np.stack(
        [
            world.render_view(p, float(h), camera, **kw)
            for p, h in tqdm(
                list(zip(xy, heading)), desc=f"render {split} views", disable=not progress
            )
        ]
    )
    return PoseQueries(
        xy, kind, world.grid.index_of_xy(xy), heading, images, str(getattr(camera, "name", camera))
    )


@torch.no_grad()
def embed_tiles_pose(
    world, model: PoseNet, indices: np.ndarray, batch: int = 256, progress: bool = True
) -> np.ndarray:
    """``(len(indices), K, D)`` float32 embeddings of the world's tiles ``indices`` (in that
    order) at every heading bin: one backbone pass per tile."""
    idx = np.asarray(indices, np.int64)
    pos = {int(t): r for r, t in enumerate(idx)}
    c = model.config
    out = np.zeros((len(idx), c.headings, c.dim), np.float32)
    device = next(model.parameters()).device
    model.eval()
    bar = tqdm(total=len(idx), desc="embed tiles x headings", disable=not progress)
    for flat, imgs in world.iter_tiles(c.aerial_px, idx, batch):
        e = model.embed_aerial_headings(to_input(imgs, device)).float().cpu().numpy()
        out[[pos[int(t)] for t in flat]] = e
        bar.update(len(flat))
    bar.close()
    return out


@torch.no_grad()
def pose_query_statistics(
    model: PoseNet, queries: PoseQueries, db_tiles: np.ndarray, tile_embeddings: np.ndarray
) -> dict:
    """:func:`wag.nn.pose_data.pose_query_arrays` of every query against the database
    ``tile_embeddings`` ``(N, K, D)`` of tiles ``db_tiles`` (``best_tile`` as a flat grid
    index), with ``kind``, in query chunks of 128."""
    db = np.asarray(db_tiles, np.int64)
    col = np.full(int(db.max()) + 1 if len(db) else 0, -1, np.int64)
    col[db] = np.arange(len(db))
    if np.any(queries.tile > len(col) - 1) or np.any(col[queries.tile] < 0):
        raise ValueError("some queries stand in tiles outside the database; sample them there")
    device = next(model.parameters()).device
    model.eval()
    n, k, d = tile_embeddings.shape
    e = torch.from_numpy(np.ascontiguousarray(tile_embeddings.reshape(n * k, d)))
    parts = []
    for s in range(0, len(queries.tile), 128):
        g = model.embed_ground(to_input(queries.images[s : s + 128], device)).float().cpu()
        sim = (g @ e.T).numpy().reshape(-1, n, k)
        sl = slice(s, s + 128)
        parts.append(pose_query_arrays(sim, col[queries.tile[sl]], queries.heading_deg[sl]))
    out = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    out["best_tile"] = db[out["best_tile"]]
    out["kind"] = queries.kind
    return out


def evaluate_pose_retrieval(
    world,
    model: PoseNet,
    camera: Any,
    split: str = "test",
    n_per_kind: int = 500,
    seed: int = 0,
    database: str = "split",
    queries: PoseQueries | None = None,
    tile_embeddings: np.ndarray | None = None,
    progress: bool = True,
) -> tuple[dict[str, dict[str, float]], dict]:
    """Retrieval with heading of a pose network in ``world``: ``({"positive": figures,
    "semi_positive": ..., "all": ...}, per-query arrays)`` (module docstring).

    Args:
        camera: a :class:`wag.world.camera.Camera` (e.g. ``Camera.from_name("fov90")``).
        database: ``"split"`` (the split's tiles) or ``"city"`` (every tile of the grid).
        queries / tile_embeddings: reuse rendered queries or embedded database tiles (in the
            database's order).
    """
    split_tiles = np.asarray(world.tile_indices_of_split(split), dtype=np.int64)
    if database not in ("split", "city"):
        raise ValueError(f"database must be 'split' or 'city'; got {database!r}")
    db = split_tiles if database == "split" else np.arange(world.grid.n_tiles, dtype=np.int64)
    if queries is None:
        queries = sample_pose_queries(
            world, split, n_per_kind, seed, camera, split_tiles, progress=progress
        )
    if tile_embeddings is None:
        tile_embeddings = embed_tiles_pose(world, model, db, progress=progress)
    stats = pose_query_statistics(model, queries, db, tile_embeddings)
    out = {"all": summarize_pose(stats)}
    for name, code in KINDS.items():
        m = stats["kind"] == code
        out[name] = summarize_pose({k: v[m] for k, v in stats.items()})
    return out, stats
