"""Rerun sink: one ``.rrd`` recording per filter run, a default blueprint, replay and snapshots.

This package is the only part of ``wag`` that imports ``rerun`` (rerun-sdk 0.41):
:mod:`~wag.rerun_log.layout` (entities, colours, blueprint), :mod:`~wag.rerun_log.logger`
(:class:`RerunLogger`, the step callback) and :mod:`~wag.rerun_log.viewer` (read-back, verify,
replay, headless snapshots, notebooks).

A recording has application id :data:`APPLICATION_ID`, recording id
``<experiment>-<system>-seed<k>`` (see :func:`recording_id`) and one timeline, ``step``; the
automatic ``log_time`` / ``log_tick`` timelines and the wall-clock recording properties are
switched off, so the recorded data depends on the run only. Entities:

* static: ``world/map`` (aerial overview, JPEG, at most :data:`MAP_MAX_PX` a side),
  ``world/grid`` (tile boundaries), ``config`` (the run's configuration, markdown),
  ``status`` (written at close: steps completed, and the error that stopped the run if any);
* per step: ``world/particles`` (a subsample, :data:`DEFAULT_SUBSAMPLE` by default, coloured by
  weight), ``world/truth``, ``world/estimate``, ``world/true_path``, ``world/estimate_path``,
  ``world/similarity`` (heat map over the tile grid), ``ground/panorama`` (the step's query
  image, the network's input), ``ground/panorama_view`` (a larger render of the same view, for
  people), the scalars ``metrics/<name>`` for each name in :data:`METRICS`, and
  ``metrics/log10/<name>`` (log10 of metres) for the distances (Rerun 0.41 plots have no
  logarithmic axis). A grid filter's run logs ``world/posterior`` (the posterior as an image over
  the map, blocks of cells summed, coloured by log mass) instead of ``world/particles``. A pose
  filter's run (a camera of limited field of view, heading unknown: ReWAG) adds the entities of
  :mod:`~wag.rerun_log.pose` (:data:`POSE_ENTITIES`: particle heading arrows, the estimate's and
  the true heading, the camera's field of view on the map) and the series :data:`POSE_METRICS`
  (heading error and spread, degrees); with a pinhole camera the camera's image sits beside the
  map.

View frame. Rerun's 2D views have ``y`` pointing down, so everything under ``world/`` is logged
in *map metres*: ``u = x - x_min`` (east) and ``v = y_max - y`` (south), where
``(x_min, y_min, x_max, y_max)`` are the grid bounds. One view unit is one metre and north is up.
The map image is scaled by its metres per pixel and the similarity heat map (the per-tile vector
reshaped to ``(rows, cols)``, row 0 north) by the tile size, so both sit exactly on the grid.

The file is written to a temporary file in the destination folder and renamed over the
destination when the logger closes, also when the run failed (the completed steps are in it),
so a good file is never replaced by a half-written one.
"""

from typing import TYPE_CHECKING

from wag._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: PEP 562)
_EXPORTS = {
    "APPLICATION_ID": "wag.rerun_log.layout",
    "DEFAULT_SUBSAMPLE": "wag.rerun_log.layout",
    "HEAT_COLORS": "wag.rerun_log.layout",
    "MAP_MAX_PX": "wag.rerun_log.layout",
    "METRICS": "wag.rerun_log.layout",
    "PARTICLE_COLORS": "wag.rerun_log.layout",
    "POSE_METRICS": "wag.rerun_log.layout",
    "POSE_ENTITIES": "wag.rerun_log.pose",
    "camera_fov_deg": "wag.rerun_log.pose",
    "frustum_strip": "wag.rerun_log.pose",
    "heading_vectors_uv": "wag.rerun_log.pose",
    "STATIC_ENTITIES": "wag.rerun_log.layout",
    "STEP_ENTITIES": "wag.rerun_log.layout",
    "WEIGHT_SPAN_NATS": "wag.rerun_log.layout",
    "default_blueprint": "wag.rerun_log.layout",
    "heat_levels": "wag.rerun_log.layout",
    "recording_id": "wag.rerun_log.layout",
    "rrd_path": "wag.rerun_log.layout",
    "step_scalars": "wag.rerun_log.layout",
    "weight_levels": "wag.rerun_log.layout",
    "RerunLogger": "wag.rerun_log.logger",
    "VULKAN_PACKAGES": "wag.rerun_log.viewer",
    "SnapshotUnavailable": "wag.rerun_log.viewer",
    "read_rows": "wag.rerun_log.viewer",
    "read_steps": "wag.rerun_log.viewer",
    "replay": "wag.rerun_log.viewer",
    "rerun_executable": "wag.rerun_log.viewer",
    "show_notebook": "wag.rerun_log.viewer",
    "snapshot": "wag.rerun_log.viewer",
    "verify": "wag.rerun_log.viewer",
    "vulkan_problem": "wag.rerun_log.viewer",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # what static tools see
    from wag.rerun_log.layout import (
        APPLICATION_ID,
        DEFAULT_SUBSAMPLE,
        HEAT_COLORS,
        MAP_MAX_PX,
        METRICS,
        PARTICLE_COLORS,
        POSE_METRICS,
        STATIC_ENTITIES,
        STEP_ENTITIES,
        WEIGHT_SPAN_NATS,
        default_blueprint,
        heat_levels,
        recording_id,
        rrd_path,
        step_scalars,
        weight_levels,
    )
    from wag.rerun_log.logger import RerunLogger
    from wag.rerun_log.pose import (
        POSE_ENTITIES,
        camera_fov_deg,
        frustum_strip,
        heading_vectors_uv,
    )
    from wag.rerun_log.viewer import (
        VULKAN_PACKAGES,
        SnapshotUnavailable,
        read_rows,
        read_steps,
        replay,
        rerun_executable,
        show_notebook,
        snapshot,
        verify,
        vulkan_problem,
    )
