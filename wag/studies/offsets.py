"""How sharply does a network's similarity peak at the agent's own position? (``wag offsets``)

The coarse database holds one aerial image per 60 m tile, so once the filter has converged the
estimate can only wander within its tile (the paper's future work: accuracy "beyond the scale of
the satellite image tile size"). A fine stage would compare the query with aerial crops centred
on a lattice of offsets around the estimate. Whether that can work depends on one measurable
thing: how the similarity of a street query to a crop centred at ``xy + offset`` falls with
``|offset|``. This module measures that on a world's street queries, before anything is built or
trained:

* ``s(offset)``: the cosine similarity of each query's panorama to the crop (the tile's own
  footprint, 60 m, at the network's aerial input size) centred ``offset`` metres from the query;
* the mean drop ``s(0) - s(offset)`` over queries, as a map over the lattice and against the
  distance;
* the *fine localisation* it would give on its own: the lattice point with the largest similarity,
  and its distance to the truth (``argmax_m``), per query.

The crops come from :meth:`wag.world.World.render_aerial` (any centre; on a real area, the mosaic
of the fetched tiles), the embeddings from the network's two branches, as the filter's.

:func:`run` (and :func:`offsets_result`, Fig. offsets' settings) is the study's entry;
:mod:`wag.figures.offsets` draws the result and makes its table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wag.config import merge


def offset_lattice(half_m: float, step_m: float) -> np.ndarray:
    """``(K, 2)`` east/north offsets (metres) of a square lattice: ``-half_m .. half_m`` in
    steps of ``step_m`` on each axis, the centre ``(0, 0)`` included, row-major from the north-west.
    """
    if not (step_m > 0 and half_m >= 0):
        raise ValueError(f"need step_m > 0 and half_m >= 0; got {step_m}, {half_m}")
    n = int(round(half_m / step_m))
    axis = step_m * np.arange(-n, n + 1, dtype=np.float64)
    north, east = np.meshgrid(axis[::-1], axis, indexing="ij")
    return np.stack([east.ravel(), north.ravel()], axis=1)


def offset_similarities(
    world: Any,
    model: Any,
    xy: np.ndarray,
    panos: np.ndarray,
    offsets: np.ndarray,
    progress: bool = False,
) -> np.ndarray:
    """``(Q, K)`` float32 cosine similarity of each query's panorama to the aerial crop centred at
    ``xy[q] + offsets[k]`` (the grid's tile footprint, the network's aerial input size)."""
    from tqdm import tqdm

    from wag.nn.embed import embed_aerial_images, embed_panoramas

    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    offsets = np.asarray(offsets, dtype=np.float64).reshape(-1, 2)
    if len(panos) != len(xy):
        raise ValueError(f"{len(panos)} panoramas for {len(xy)} positions")
    px, tile_m = int(model.config.aerial_px), float(world.grid.tile_m)
    g = embed_panoramas(model, np.asarray(panos))
    out = np.empty((len(xy), len(offsets)), dtype=np.float32)
    for q in tqdm(range(len(xy)), desc="offset crops", unit="query", disable=not progress):
        crops = np.stack([world.render_aerial(xy[q] + o, tile_m, px) for o in offsets])
        out[q] = embed_aerial_images(model, crops) @ g[q]
    return out


def summarize_offsets(
    offsets: np.ndarray, sims: np.ndarray, sigma: float = 0.1, bin_m: float | None = None
) -> dict[str, Any]:
    """What the similarities say about a fine stage.

    Returns ``mean_drop`` ``(K,)`` (the mean over queries of ``s(0) - s(offset)``), the radial
    profile (``radius_m``, ``drop_median``, ``drop_q25``, ``drop_q75`` per distance bin of
    ``bin_m``, default the lattice step), ``sigma_radius_m`` (the smallest binned distance whose
    median drop reaches ``sigma``: nearer than that, a Gaussian model of width ``sigma`` on the
    drop can hardly tell crops apart; ``nan`` if never), and ``argmax_m`` ``(Q,)`` with its
    median and the shares within 10 and 20 m.
    """
    offsets = np.asarray(offsets, dtype=np.float64)
    s = np.asarray(sims, dtype=np.float64)
    dist = np.hypot(offsets[:, 0], offsets[:, 1])
    centre = int(np.argmin(dist))
    if dist[centre] > 1e-9:
        raise ValueError("the offsets must include (0, 0)")
    drop = s[:, [centre]] - s
    nonzero = dist[dist > 0]
    step = float(bin_m if bin_m is not None else (nonzero.min() if nonzero.size else 1.0))
    bins = np.round(dist / step).astype(int)
    radius, med, q25, q75 = [], [], [], []
    for b in np.unique(bins):
        d = drop[:, bins == b].ravel()
        radius.append(b * step)
        med.append(float(np.median(d)))
        q25.append(float(np.quantile(d, 0.25)))
        q75.append(float(np.quantile(d, 0.75)))
    med_a = np.array(med)
    reach = np.nonzero(med_a >= sigma)[0]
    argmax_m = dist[np.argmax(s, axis=1)]
    return {
        "mean_drop": drop.mean(axis=0),
        "radius_m": np.array(radius),
        "drop_median": med_a,
        "drop_q25": np.array(q25),
        "drop_q75": np.array(q75),
        "sigma": float(sigma),
        "sigma_radius_m": float(radius[reach[0]]) if reach.size else float("nan"),
        "argmax_m": argmax_m,
        "argmax_median_m": float(np.median(argmax_m)),
        "within_10m": float(np.mean(argmax_m <= 10.0 + 1e-9)),
        "within_20m": float(np.mean(argmax_m <= 20.0 + 1e-9)),
    }


def offset_profiles(
    networks: Sequence[str],
    world_seed: int,
    *,
    preset: str = "chicago",
    n_queries: int = 40,
    half_m: float = 90.0,
    step_m: float = 10.0,
    sigma: float = 0.1,
    split: str = "test",
    progress: bool = True,
) -> dict[str, Any]:
    """Every network's similarities and summary on ``n_queries`` positive and ``n_queries``
    semi-positive street queries of ``split`` in world ``world_seed`` (the same queries and
    crops for every network of the same input sizes)."""
    from wag.nn.checkpoint import checkpoint_for
    from wag.nn.evaluate import sample_queries
    from wag.world.world import world_for

    world = world_for(preset, int(world_seed))
    offsets = offset_lattice(half_m, step_m)
    out: dict[str, Any] = {
        "world_seed": int(world_seed),
        "preset": preset,
        "offsets": offsets,
        "networks": {},
    }
    queries: dict[tuple[int, int], Any] = {}
    for name in networks:
        model, _meta = checkpoint_for(name)
        hw = tuple(int(v) for v in model.config.pano_hw)
        if hw not in queries:
            queries[hw] = sample_queries(world, split, n_queries, 0, hw, progress=progress)
        qs = queries[hw]
        sims = offset_similarities(world, model, qs.xy, qs.panos, offsets, progress)
        out["networks"][name] = {"sims": sims, **summarize_offsets(offsets, sims, sigma)}
    return out


#: :func:`run`'s settings: :func:`offset_profiles`'s arguments; by default Fig. offsets' full
#: mode, the four shipped networks on their validation world 1900.
DEFAULT_CONF: dict[str, Any] = {
    "networks": ("baseline", "trinomial", "triplet", "infonce"),
    "world_seed": 1900,
    "preset": "chicago",
    "n_queries": 40,
    "half_m": 90.0,
    "step_m": 10.0,
    "sigma": 0.1,
    "split": "test",
    "progress": True,
}
#: Fig. offsets' quick mode: two networks, a few queries and a small lattice in world 0.
QUICK_CONF: dict[str, Any] = {
    "networks": ("baseline", "trinomial"),
    "world_seed": 0,
    "n_queries": 2,
    "half_m": 20.0,
    "progress": False,
}


def run(conf: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """:func:`offset_profiles` with ``conf`` merged over :data:`DEFAULT_CONF`."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.offsets.run")
    return offset_profiles(list(c.pop("networks")), c.pop("world_seed"), **c)


def offsets_result(quick: bool) -> dict[str, Any]:
    """:func:`offset_profiles` as Fig. offsets shows it: the four shipped networks on their
    validation world 1900 (quick mode: :data:`QUICK_CONF`, two networks, a few queries and a
    small lattice in world 0)."""
    return run(QUICK_CONF if quick else None)


def format_offsets(result: dict[str, Any]) -> str:
    """The summary as text: one line per network."""
    offsets = result["offsets"]
    half = float(np.abs(offsets).max())
    step = float(np.diff(np.unique(offsets[:, 0]))[0]) if len(offsets) > 1 else 0.0
    lines = [
        f"world {result['preset']} seed {result['world_seed']}: crops of one tile footprint "
        f"at offsets up to +-{half:g} m in steps of {step:g} m",
        f"{'network':24} {'queries':>7} {'drop 10 m':>9} {'drop 30 m':>9} {'drop 60 m':>9} "
        f"{'sigma reached':>13} {'argmax med':>10} {'<=10 m':>7} {'<=20 m':>7}",
    ]
    for name, r in result["networks"].items():

        def at(m: float, r: dict = r) -> str:
            k = np.nonzero(np.isclose(r["radius_m"], m))[0]
            return f"{r['drop_median'][k[0]]:.3f}" if k.size else "-"

        reach = r["sigma_radius_m"]
        lines.append(
            f"{name:24} {len(r['argmax_m']):7d} {at(10):>9} {at(30):>9} {at(60):>9} "
            f"{('never' if np.isnan(reach) else f'{reach:g} m'):>13} "
            f"{r['argmax_median_m']:8.1f} m {r['within_10m']:7.0%} {r['within_20m']:7.0%}"
        )
    sigma = next(iter(result["networks"].values()))["sigma"] if result["networks"] else 0.1
    lines.append(
        "drop: median over queries of s(0) - s(offset) at that distance; sigma reached: the "
        f"nearest distance whose median drop is >= sigma ({sigma:g}); argmax: distance of the "
        "best crop to the truth"
    )
    return "\n".join(lines)
