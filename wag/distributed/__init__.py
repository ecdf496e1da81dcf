"""Scale out on Ray: two jobs outgrow one machine, and both are embarrassingly parallel.

* **The tile embeddings** (``wag embed WORLD CKPT --ray``, :class:`RayTileEmbedder` from
  :func:`tile_runners`, :mod:`wag.distributed.tiles`): the tiles' chunks rendered and embedded by
  Ray Data tasks and actors, saved by the driver into the local path's cache (the same file,
  with the same sha256, as a local run);
* **Sweeps** (``wag run ... --ray``, :class:`RaySweep`, :mod:`wag.distributed.sweep`): one Ray
  task per run, the local runner's files; each run's tile embeddings shared through the object
  store.

The cluster (:func:`connect`, the ``--ray`` options, the shared-storage check) is
:mod:`wag.distributed.cluster`. Ray is an optional extra: ``pip install -e '.[distributed]'``.

>>> runner = tile_runners(address="head:6379")  # doctest: +SKIP
>>> run_many(plan, runs_dir, executor=RaySweep("head:6379"))  # doctest: +SKIP
"""

from typing import TYPE_CHECKING

from wag._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: PEP 562)
_EXPORTS = {
    "CONNECT_TIMEOUT_S": "wag.distributed.cluster",
    "add_ray_options": "wag.distributed.cluster",
    "check_reachable": "wag.distributed.cluster",
    "check_shared": "wag.distributed.cluster",
    "cluster_size": "wag.distributed.cluster",
    "connect": "wag.distributed.cluster",
    "ray_settings": "wag.distributed.cluster",
    "require_ray": "wag.distributed.cluster",
    "RaySweep": "wag.distributed.sweep",
    "EmbedJob": "wag.distributed.tiles",
    "RayTileEmbedder": "wag.distributed.tiles",
    "tile_runners": "wag.distributed.tiles",
    "world_spec_of": "wag.distributed.tiles",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # what static tools see
    from wag.distributed.cluster import (
        CONNECT_TIMEOUT_S,
        add_ray_options,
        check_reachable,
        check_shared,
        cluster_size,
        connect,
        ray_settings,
        require_ray,
    )
    from wag.distributed.sweep import RaySweep
    from wag.distributed.tiles import EmbedJob, RayTileEmbedder, tile_runners, world_spec_of
