"""What a pose filter's run (:mod:`wag.filter.pose`, a camera of limited field of view whose
heading is unknown: ReWAG, Downes et al., arXiv 2308.07432) adds to a recording.

Entities, logged only at steps whose record carries ``headings_deg`` (a planar run's recording
is unchanged):

* ``world/headings``: one short arrow per particle of a uniform subsample of the logged
  particles (:func:`arrow_subset`, at most ``heading_arrows`` of them), from the particle along
  its heading, :data:`PARTICLE_ARROW_TILES` tiles long, coloured by weight as the particles;
* ``world/estimate_heading`` and ``world/true_heading``: the circular-mean heading from the
  estimate and the true heading from the truth (when known), :data:`HEADING_ARROW_TILES` long;
* ``world/estimate_frustum`` and ``world/true_frustum``: the camera's horizontal field of view
  on the map, one strip ``[left end, apex, right end]``: two rays from the position at
  ``heading - fov / 2`` and ``heading + fov / 2``, :data:`FRUSTUM_TILES` tiles long (only when
  the run's camera is a pinhole: :func:`camera_fov_deg`);
* the scalars ``metrics/heading_error_deg`` and ``metrics/heading_spread_deg``
  (:data:`wag.rerun_log.layout.POSE_METRICS`).

Conventions. A heading ``theta`` is in degrees clockwise from north; its forward unit vector
(east, north) is ``(sin theta, cos theta)``, which in the view frame of :mod:`wag.rerun_log`
(``u`` east, ``v`` south, metres) is ``(sin theta, -cos theta)`` (:func:`heading_vectors_uv`).
The filter tracks the *camera's* heading (the direction of travel plus the mounting yaw, as
:func:`wag.experiments.inputs.camera_heading` gives the truth), so the frustum is centred on it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr

from wag.rerun_log.layout import PARTICLE_COLORS, POSE_SERIES_STYLE

#: Particle arrows logged per step (a uniform subsample of the logged particles) by default.
HEADING_ARROWS = 2000
#: Length of a particle's heading arrow, tiles.
PARTICLE_ARROW_TILES = 0.4
#: Length of the estimate's and the truth's heading arrows, tiles.
HEADING_ARROW_TILES = 1.2
#: Length of the field-of-view rays, tiles.
FRUSTUM_TILES = 2.0
#: Entities a pose run adds (at every step with headings; the truth's only when it is known,
#: the frustums only for a pinhole camera).
POSE_ENTITIES = (
    "world/headings",
    "world/estimate_heading",
    "world/true_heading",
    "world/estimate_frustum",
    "world/true_frustum",
)
ESTIMATE_COLOR, TRUTH_COLOR = (255, 60, 60), (40, 230, 90)


def camera_fov_deg(meta: dict[str, Any]) -> float | None:
    """The horizontal field of view (degrees) of the run's pinhole camera, read from
    ``meta["config"]["camera"]["name"]`` (an experiment's configuration) or ``meta["camera"]``
    (a name, a dict with ``name`` or ``fov_deg``, or a :class:`wag.world.camera.Camera`); ``None``
    for the 360-degree panorama or a run without a camera."""
    from wag.world.camera import Camera

    config = meta.get("config")
    cam = config.get("camera") if isinstance(config, dict) else None
    cam = cam if cam is not None else meta.get("camera")
    if cam is None:
        return None
    if isinstance(cam, dict):
        if "name" not in cam and "fov_deg" in cam:
            fov = float(cam["fov_deg"])
            return None if fov >= 360.0 else fov
        cam = cam.get("name")
    if isinstance(cam, str):
        cam = Camera.from_name(cam)
    if not isinstance(cam, Camera):
        raise ValueError(
            f"the run's camera must be a name ('fov90', 'pano'), a dict with 'name' or a Camera; "
            f"got {cam!r}"
        )
    return None if cam.kind == "panorama" else float(cam.fov_deg)


def heading_vectors_uv(headings_deg: np.ndarray, length_m: float) -> np.ndarray:
    """``(N, 2)`` float32 view-frame vectors (``u`` east, ``v`` south, metres) of length
    ``length_m`` along ``(N,)`` headings (degrees clockwise from north): ``L (sin, -cos)``."""
    rad = np.deg2rad(np.asarray(headings_deg, dtype=np.float64))
    return (length_m * np.stack([np.sin(rad), -np.cos(rad)], axis=-1)).astype(np.float32)


def frustum_strip(
    apex_uv: np.ndarray, heading_deg: float, fov_deg: float, length_m: float
) -> np.ndarray:
    """``(3, 2)`` float32 strip ``[left end, apex, right end]`` of a field of view ``fov_deg``
    wide looking along ``heading_deg``, rays ``length_m`` long, in view-frame metres."""
    half = 0.5 * float(fov_deg)
    ends = heading_vectors_uv(np.array([heading_deg - half, heading_deg + half]), length_m)
    apex = np.asarray(apex_uv, dtype=np.float32).reshape(2)
    return np.stack([apex + ends[0], apex, apex + ends[1]]).astype(np.float32)


def arrow_subset(m: int, n_arrows: int) -> np.ndarray:
    """Indices into the ``m`` logged particles of the ones drawn with arrows: every
    ``m // n_arrows``-th from 0, ``min(m, n_arrows)`` of them (the logged particles are already a
    seeded systematic subsample, so this one is uniform too)."""
    if m <= n_arrows:
        return np.arange(m)
    return np.arange(n_arrows) * (m // n_arrows)


def log_pose_static(rec: rr.RecordingStream, *, frustum: bool) -> None:
    """Styles of the pose entities and series (logged once, at the first step with headings)."""
    ui = rr.components.Radius.ui_points
    rec.log(
        "world/headings",
        rr.AnnotationContext([(i, "", tuple(c)) for i, c in enumerate(PARTICLE_COLORS)]),
        static=True,
    )
    rec.log("world/headings", rr.Arrows2D.from_fields(radii=ui(1.0), draw_order=11.0), static=True)
    for who, color, order in (("estimate", ESTIMATE_COLOR, 32.0), ("true", TRUTH_COLOR, 33.0)):
        rec.log(
            f"world/{who}_heading",
            rr.Arrows2D.from_fields(colors=[color], radii=ui(3.0), draw_order=order),
            static=True,
        )
        if frustum:
            rec.log(
                f"world/{who}_frustum",
                rr.LineStrips2D.from_fields(colors=[color], radii=ui(2.0), draw_order=order - 4),
                static=True,
            )
    for name, (label, color) in POSE_SERIES_STYLE.items():
        rec.log(f"metrics/{name}", rr.SeriesLines(names=label, colors=[color]), static=True)


def pose_items(
    tile_m: float,
    fov_deg: float | None,
    arrows: tuple[np.ndarray, np.ndarray, np.ndarray],
    est: tuple[np.ndarray, float],
    truth: tuple[np.ndarray, float] | None,
) -> list[tuple[str, Any]]:
    """The ``(entity, item)`` pairs of one step: ``arrows`` ``(uv, headings_deg, levels)`` of
    the particles drawn, ``est`` and ``truth`` ``(uv, heading_deg)`` (view-frame metres)."""
    uv, headings, levels = arrows
    items: list[tuple[str, Any]] = [
        (
            "world/headings",
            (uv, heading_vectors_uv(headings, PARTICLE_ARROW_TILES * tile_m), levels),
        )
    ]
    for who, pose in (("estimate", est), ("true", truth)):
        if pose is None:
            continue
        apex, heading = np.asarray(pose[0], np.float32).reshape(1, 2), float(pose[1])
        vec = heading_vectors_uv(np.array([heading]), HEADING_ARROW_TILES * tile_m)
        items.append((f"world/{who}_heading", (apex, vec)))
        if fov_deg is not None:
            strip = frustum_strip(apex, heading, fov_deg, FRUSTUM_TILES * tile_m)
            items.append((f"world/{who}_frustum", strip))
    return items


def pose_columns(entity: str, items: list[Any]) -> Any:
    """The Rerun columns of ``items`` (one per step, from :func:`pose_items`) of ``entity``."""
    if entity == "world/headings":
        cols = rr.Arrows2D.columns(
            origins=np.concatenate([uv for uv, _, _ in items]),
            vectors=np.concatenate([vec for _, vec, _ in items]),
            class_ids=np.concatenate([c for _, _, c in items]),
        )
        return cols.partition([len(uv) for uv, _, _ in items])
    if entity.endswith("_heading"):
        return rr.Arrows2D.columns(
            origins=np.concatenate([o for o, _ in items]),
            vectors=np.concatenate([v for _, v in items]),
        )
    if entity.endswith("_frustum"):
        return rr.LineStrips2D.columns(strips=list(items))
    raise ValueError(f"{entity!r} is not a pose entity; expected one of {POSE_ENTITIES}")
