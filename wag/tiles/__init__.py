"""The tiles of a map and their embeddings: what the filter's measurement compares each query
with.

* :mod:`wag.tiles.similarity`: the tile embeddings in memory (:class:`TileEmbeddings`: float32,
  bfloat16 or int8) and a query's similarity with every tile;
* :mod:`wag.tiles.maxsearch`: the similarity at the particles' tiles only
  (:class:`OccupiedSimilarity`) and an approximate ``max(s)`` (:class:`MaxIndex`);
* :mod:`wag.tiles.cache`: the embedding caches on disk, the tiles' per world and network
  (:func:`tile_embeddings`) and a route's queries (:func:`route_embeddings`);
* :mod:`wag.tiles.dense`: denser embeddings than one per tile (:func:`dense_embeddings`);
* :mod:`wag.tiles.database` and :mod:`wag.tiles.build`: the tile database, the one file of a
  world's tile embeddings with its grid, frame, checkpoint and map that ``wag embed WORLD CKPT
  --out`` writes (:func:`build_tile_database`) and a :class:`~wag.localizer.Localizer` loads
  (:func:`load_tile_database`).

>>> db = load_tile_database("tiles.npz")  # doctest: +SKIP
>>> tiles = TileEmbeddings(db.embeddings, dtype="int8")  # doctest: +SKIP
>>> s = tiles.similarity(query)  # (n_tiles,) float32 cosine similarities  # doctest: +SKIP
"""

from typing import TYPE_CHECKING

from wag._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: PEP 562)
_EXPORTS = {
    "build_tile_database": "wag.tiles.build",
    "RouteEmbeddings": "wag.tiles.cache",
    "map_image": "wag.tiles.cache",
    "route_embeddings": "wag.tiles.cache",
    "tile_embeddings": "wag.tiles.cache",
    "world_key": "wag.tiles.cache",
    "TileDatabase": "wag.tiles.database",
    "TileDatabaseError": "wag.tiles.database",
    "load_tile_database": "wag.tiles.database",
    "save_tile_database": "wag.tiles.database",
    "cell_grid": "wag.tiles.dense",
    "dense_embeddings": "wag.tiles.dense",
    "MAX_SEARCH": "wag.tiles.maxsearch",
    "MaxIndex": "wag.tiles.maxsearch",
    "OccupiedSimilarity": "wag.tiles.maxsearch",
    "STORAGE_DTYPES": "wag.tiles.similarity",
    "TileEmbeddings": "wag.tiles.similarity",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # what static tools see
    from wag.tiles.build import build_tile_database
    from wag.tiles.cache import (
        RouteEmbeddings,
        map_image,
        route_embeddings,
        tile_embeddings,
        world_key,
    )
    from wag.tiles.database import (
        TileDatabase,
        TileDatabaseError,
        load_tile_database,
        save_tile_database,
    )
    from wag.tiles.dense import cell_grid, dense_embeddings
    from wag.tiles.maxsearch import MAX_SEARCH, MaxIndex, OccupiedSimilarity
    from wag.tiles.similarity import STORAGE_DTYPES, TileEmbeddings
