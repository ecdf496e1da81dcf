"""What generalises: the networks' measurements along the routes of unseen worlds
(``wag diagnose``).

For each world seed and network, every route step's query is compared with the world's whole tile
database (the filter's view) and the test region's retrieval table is measured (the loss
ablation's view):

* ``rank``: 0-based rank of the true tile among all tiles (ties count against the query);
* ``z``: ``max_j s_j - s_true``, the WAG measurement at the truth (Eq. 4); the Gaussian model
  gives the true tile a likelihood of ``exp(-z^2 / 2 sigma^2)`` relative to the best tile;
* ``lookalikes``: tiles with ``z_j < sigma``, i.e. within one sigma of the best match: how many
  places the measurement cannot tell from the truth.

A world is *seen* by a network when it is one of the network's training or validation worlds
(:func:`wag.nn.checkpoint.trained_on`); the output says so rather than refusing, because
diagnosing a network on the world it learnt is the point of the comparison.

:func:`run` is the study's entry (by default the settings of ``wag diagnose``);
:func:`tile_oracle_errors` runs the filter on a perfect tile measurement, the floor of any network.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wag.config import merge

#: The WAG sigma (Eq. 4) that defines a look-alike tile unless another is given.
DEFAULT_SIGMA = 0.1


@dataclass(frozen=True)
class RouteDiagnosis:
    """Per-step measurement quality of one network along one route (arrays of length T)."""

    rank: np.ndarray
    z: np.ndarray
    lookalikes: np.ndarray
    #: whether the true tile beats each of its (up to 8) neighbours: what tracking needs, where
    #: the particles straddle a few tiles (empty without a grid)
    neighbour_best: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, bool))

    def summary(self) -> dict[str, float]:
        out = {
            "median_rank": float(np.median(self.rank)),
            "top100_share": float(np.mean(self.rank < 100)),
            "median_z": float(np.median(self.z)),
            "median_lookalikes": float(np.median(self.lookalikes)),
        }
        if self.neighbour_best.size:
            out["neighbour_best_share"] = float(np.mean(self.neighbour_best))
        return out


def route_diagnosis(
    similarity: np.ndarray,
    true_tile: np.ndarray,
    sigma: float = DEFAULT_SIGMA,
    grid: Any = None,
) -> RouteDiagnosis:
    """Rank, ``z`` and look-alike count of each step from its similarity to every tile.

    Args:
        similarity: ``(T, n_tiles)`` float cosine similarities of the route's queries.
        true_tile: ``(T,)`` int flat index of the tile each step stands in (``>= 0``).
        sigma: look-alike threshold on ``z``.
        grid: the tiles' :class:`wag.geo.TileGrid`; with it, ``neighbour_best`` says whether the
            true tile's similarity is above each of its 8 neighbours' (those on the grid).
    """
    s = np.asarray(similarity, dtype=np.float64)
    k = np.asarray(true_tile, dtype=np.int64)
    if s.ndim != 2 or k.shape != (s.shape[0],):
        raise ValueError(f"similarity must be (T, n) and true_tile (T,); got {s.shape}, {k.shape}")
    if np.any((k < 0) | (k >= s.shape[1])):
        raise ValueError("true_tile must index the tiles (a route step off the grid?)")
    if not np.all(np.isfinite(s)):
        raise ValueError("similarity holds NaN or inf; recompute the embeddings")
    s_true = s[np.arange(len(k)), k]
    s_max = s.max(axis=1)
    rank = np.sum(s >= s_true[:, None], axis=1) - 1  # ties count against the query
    lookalikes = np.sum((s_max[:, None] - s) < sigma, axis=1)
    best = np.zeros(0, bool)
    if grid is not None:
        ij = grid.ij_of_index(k)
        best = np.ones(len(k), bool)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                i, j = ij[:, 0] + di, ij[:, 1] + dj
                on = (di, dj) != (0, 0)
                on = on & (i >= 0) & (i < grid.rows) & (j >= 0) & (j < grid.cols)
                nb = np.where(on, i * grid.cols + j, 0)
                best &= ~on | (s[np.arange(len(k)), nb] < s_true)
    return RouteDiagnosis(
        rank=rank.astype(np.int64), z=s_max - s_true, lookalikes=lookalikes, neighbour_best=best
    )


def diagnose(
    networks: Sequence[str],
    world_seeds: Sequence[int],
    routes: Sequence[str] = ("C-1", "C-2", "C-3"),
    *,
    preset: str = "chicago",
    sigma: float = DEFAULT_SIGMA,
    n_queries: int = 500,
    progress: bool = True,
    retrieval: bool = True,
) -> list[dict[str, Any]]:
    """One row per (world seed, network): route summaries, per-step arrays and retrieval.

    Each world's tiles are rendered once for every network (:func:`tile_embeddings`), its route
    panoramas once for every network of the same input size; all of it is cached on disk.
    """
    from wag.nn.checkpoint import checkpoint_for, trained_on
    from wag.nn.evaluate import evaluate_networks
    from wag.world.world import world_for

    rows: list[dict[str, Any]] = []
    models = {name: checkpoint_for(name) for name in networks}
    for seed in world_seeds:
        world = world_for(preset, int(seed))
        tiles = _world_tiles(world, models, progress)
        evaluated = (
            evaluate_networks(
                world,
                {n: m for n, (m, _) in models.items()},
                "test",
                n_queries,
                0,
                progress=progress,
            )
            if retrieval
            else {}
        )
        for name, (model, meta) in models.items():
            row: dict[str, Any] = {
                "world_seed": int(seed),
                "network": name,
                "seen": trained_on(meta, preset, int(seed)),
                "routes": _route_rows(world, model, tiles[name], routes, sigma, progress),
            }
            if retrieval:
                row["retrieval"] = {k: r.to_dict() for k, r in evaluated[name][0].items()}
            rows.append(row)
    return rows


def _world_tiles(world: Any, models: dict[str, Any], progress: bool) -> dict[str, np.ndarray]:
    """``{network: (n_tiles, D) tile embeddings}`` of ``world``, the tiles rendered once per
    aerial input size for every network of that size (:func:`wag.tiles.cache.tile_embeddings`)."""
    from wag.tiles.cache import tile_embeddings

    by_px: dict[int, dict[str, Any]] = {}
    for name, (model, _) in models.items():
        by_px.setdefault(int(model.config.aerial_px), {})[name] = model
    tiles: dict[str, np.ndarray] = {}
    for px, group in by_px.items():
        tiles.update(tile_embeddings(world, group, px, progress))
    return tiles


def _route_rows(
    world: Any,
    model: Any,
    e: np.ndarray,
    routes: Sequence[str],
    sigma: float,
    progress: bool,
) -> dict[str, dict[str, Any]]:
    """``{route: summary and per-step lists}`` of :func:`route_diagnosis` for one network, its
    route queries from the cache (:func:`wag.tiles.cache.route_embeddings`)."""
    from wag.tiles.cache import route_embeddings

    out = {}
    for rname in routes:
        route = world.route(rname)
        q = route_embeddings(world, route, model, len(route.xy), progress=progress).embeddings
        truth = world.grid.index_of_xy(np.asarray(route.xy, dtype=np.float64))
        d = route_diagnosis(q @ e.T, truth, sigma, world.grid)
        out[rname] = {
            **d.summary(),
            "rank": d.rank.tolist(),
            "z": d.z.tolist(),
            "lookalikes": d.lookalikes.tolist(),
        }
    return out


def _share(v: float | None) -> str:
    return f"{'-':>8}" if v is None else f"{100 * v:7.0f}%"


def format_diagnosis(rows: list[dict[str, Any]], sigma: float = DEFAULT_SIGMA) -> str:
    """A plain-text table: per (world, network, route) the median rank of the true tile, the
    share of steps ranking it in the top 100, median ``z`` and look-alikes, the share of steps
    where it beats its 8 neighbours (``3x3 best``), then the test
    region's R@1 for positive and semi-positive queries (``*`` marks a seen world)."""
    head = (
        f"{'world':>5} {'network':<18} {'route':<9} {'rank med':>9} {'top100':>7} "
        f"{'z med':>6} {f'z<{sigma:g} med':>10} {'3x3 best':>8} {'R@1 pos':>8} {'R@1 semi':>9}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        ret = r.get("retrieval", {})
        pos = ret.get("positive", {}).get("recall_1")
        semi = ret.get("semi_positive", {}).get("recall_1")
        for i, (rname, d) in enumerate(r["routes"].items()):
            tail = ""
            if i == 0 and ret:
                tail = f" {100 * pos:7.1f}% {100 * semi:8.1f}%"
            world = f"{r['world_seed']}{'*' if r['seen'] else ''}"
            lines.append(
                f"{world:>5} {r['network']:<18} {rname:<9} {d['median_rank']:>9.0f} "
                f"{100 * d['top100_share']:6.0f}% {d['median_z']:6.3f} "
                f"{d['median_lookalikes']:>10.0f} {_share(d.get('neighbour_best_share'))}{tail}"
            )
    lines.append("* a world the network was trained or validated on (seen)")
    return "\n".join(lines)


def tile_oracle_errors(
    experiment: str,
    seeds: Sequence[int],
    accuracy: float = 1.0,
    runs_dir: str = "runs/oracle",
    system: str = "wag",
    oracle_seed: int = 0,
    wrong: str = "uniform",
) -> list[float]:
    """Average errors of ``experiment`` when the measurement is a tile oracle: one-hot tile
    embeddings, and each step's query the embedding of the tile the agent stands in (with
    probability ``accuracy``; otherwise of a tile drawn from a generator seeded by
    ``oracle_seed``: any tile for ``wrong="uniform"``, one of its 8 neighbours for
    ``wrong="neighbour"``, the look-alike a network confuses), through ``system``'s measurement
    model (:func:`wag.system.fits.make_measurement`: its sigma, or its fitted beta) and
    filter. The floor of any measurement that names a tile: what a perfect network
    would reach (``accuracy`` 1).
    """
    if wrong not in ("uniform", "neighbour"):
        raise ValueError(f"wrong must be 'uniform' or 'neighbour'; got {wrong!r}")
    from wag.experiments.runner import run_experiment
    from wag.system.presets import make_config

    if not 0.0 <= float(accuracy) <= 1.0:
        raise ValueError(f"accuracy must be in [0, 1]; got {accuracy!r}")
    prepare = oracle_prepare(accuracy, oracle_seed, wrong)
    conf = make_config(experiment, system)
    out = []
    for seed in seeds:
        path = run_experiment(
            conf,
            int(seed),
            f"{runs_dir}/acc{accuracy:g}-{wrong}",
            rerun=False,
            progress=False,
            prepare=prepare,
            fingerprint={
                "tile_oracle": float(accuracy),
                "oracle_seed": int(oracle_seed),
                "wrong": wrong,
            },
        )
        out.append(float(json.loads(Path(path).read_text())["metrics"]["average_error_m"]))
    return out


def oracle_tiles(
    grid: Any, own: np.ndarray, accuracy: float, rng: np.random.Generator, wrong: str
) -> np.ndarray:
    """The tile each step's oracle names: ``own`` (flat indices) with probability ``accuracy``,
    else a tile drawn from ``rng``: any tile (``wrong="uniform"``) or one of the 8 neighbours on
    the grid (``"neighbour"``; the tile itself at the edge when the draw falls off)."""
    n = len(own)
    if wrong == "uniform":
        other = rng.integers(0, grid.n_tiles, n)
    else:
        ij = grid.ij_of_index(own)
        step = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0)])
        nb = ij + step[rng.integers(0, 8, n)]
        nb = np.clip(nb, 0, [grid.rows - 1, grid.cols - 1])
        other = nb[:, 0] * grid.cols + nb[:, 1]
    return np.where(rng.random(n) < accuracy, own, other)


def oracle_prepare(accuracy: float, oracle_seed: int, wrong: str) -> Any:
    """``conf -> RunInputs`` of the tile oracle (:func:`tile_oracle_errors`): one-hot tile
    embeddings, the queries those of :func:`oracle_tiles` (a generator seeded by
    ``oracle_seed``), the system's measurement model."""
    from wag.experiments.loop import RunInputs
    from wag.system.fits import make_measurement
    from wag.tiles.similarity import TileEmbeddings
    from wag.world.world import world_for

    def prepare(conf: dict[str, Any]) -> Any:
        world = world_for(conf["world"]["preset"], conf["world"]["seed"])
        grid = world.grid
        route = world.route(conf["route"])
        n = (
            len(route.xy)
            if conf["max_steps"] is None
            else min(int(conf["max_steps"]), len(route.xy))
        )
        truth = np.asarray(route.xy, dtype=np.float64)[:n]
        own = grid.index_of_xy(truth)
        named = oracle_tiles(grid, own, accuracy, np.random.default_rng([oracle_seed, 8011]), wrong)
        e = np.eye(grid.n_tiles, dtype=np.float32)
        model, _ = make_measurement(conf["system"], progress=False)
        return RunInputs(
            grid=grid,
            truth_xy=truth,
            tiles=TileEmbeddings(e),
            queries=e[named],
            measurement=model,
            provenance={
                "tile_oracle": {
                    "accuracy": float(accuracy),
                    "seed": int(oracle_seed),
                    "wrong": wrong,
                }
            },
        )

    return prepare


#: :func:`run`'s settings: :func:`diagnose`'s arguments, by default those of ``wag diagnose``.
DEFAULT_CONF: dict[str, Any] = {
    "networks": ("seen-city-baseline", "seen-city-trinomial", "baseline", "trinomial"),
    "world_seeds": (0, 1, 2, 3, 4),
    "routes": ("C-1", "C-2", "C-3"),
    "preset": "chicago",
    "sigma": DEFAULT_SIGMA,
    "n_queries": 500,
    "progress": True,
    "retrieval": True,
}


def run(conf: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """:func:`diagnose` with ``conf`` merged over :data:`DEFAULT_CONF`."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.diagnose.run")
    return diagnose(list(c.pop("networks")), list(c.pop("world_seeds")), list(c.pop("routes")), **c)
