"""The camera of a :class:`~wag.localizer.Localizer`: which images it takes and what a step of
a limited-field-of-view camera needs (issue 28; ReWAG: Downes et al., "Wide-Area Geolocalization
with a Limited Field of View Camera in Challenging Urban Environments", arXiv 2308.07432).

Three ways to localise, by camera and network:

* the 360-degree panorama (``camera=None`` or ``"pano"``) with a panorama network: today's
  localiser (WAG), north-aligned panoramas, east/north odometry, the planar filter;
* a pinhole camera (``"fov90"``, a :class:`wag.world.camera.Camera`) with a *pose* network
  (:class:`wag.nn.pose.PoseNet`, e.g. ``rewag-fov90``): the ground branch embeds the camera's
  image at the network's input size, the tile database holds one embedding per tile and
  heading bin (``(n_tiles, K * D)`` in the file, searched as ``n_tiles * K`` rows, row ``tile *
  K + k``: the tile seen with the camera at heading bin ``k``, centred at ``360 k / K``), the
  filter runs over ``(x, y, heading)`` (:class:`wag.filter.pose.PoseParticleFilter`) and the
  odometry is body-frame: ``(forward_m, left_m, dyaw_deg)`` since the previous image, in the
  camera's frame at that image (degrees clockwise);
* a pinhole camera with a panorama network under the ``fov-agnostic`` system (its
  ``system.ground_view`` is ``camera``): the image stretched to the panorama input, one north-up
  embedding per tile, the planar filter and east/north odometry (the heading is given, not
  found), the baseline of the experiments (:func:`wag.experiments.inputs.camera_embeddings`).

A pinhole image must be the camera's size, which must be the pose network's input size (no
resizing: the focal length in pixels is part of what the network learnt).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from wag.errors import UserError
from wag.localizer.panorama import check_panorama
from wag.nn.pose import is_pose_config
from wag.world.camera import Camera

#: The experiment whose settings a camera localiser takes by default (per camera name, when
#: there is one of that name: ``chicago-c1-fov72`` for ``fov72``).
CAMERA_PRESET = "chicago-c1-{name}"
DEFAULT_CAMERA_PRESET = "chicago-c1-fov90"


def pose_bins(model_config: dict[str, Any] | None) -> int | None:
    """``K``, the heading bins of a pose network's ``model_config`` (a tile database's or a
    checkpoint's), or ``None`` for a panorama network."""
    if model_config is None or not is_pose_config(model_config):
        return None
    return int(model_config["headings"])


def as_camera(camera: Any) -> Camera | None:
    """``camera`` as a :class:`Camera` (a name goes through :meth:`Camera.from_name`), or
    ``None`` for the 360-degree panorama (``None`` or a panorama camera)."""
    if camera is None:
        return None
    if isinstance(camera, str):
        try:
            camera = Camera.from_name(camera)
        except ValueError as exc:
            raise UserError(f"camera={camera!r}: {exc}") from None
    if not isinstance(camera, Camera):
        raise UserError(
            f"camera={camera!r}: give a wag.world.camera.Camera, a camera name (pano, fov90, "
            "fov72, fovNN) or None (the panorama)"
        )
    if getattr(camera, "fov_range", None) is not None:
        raise UserError(
            f"camera {camera.name}: a field of view drawn per sample is for training only; give "
            "the robot's camera (e.g. fov90)"
        )
    return None if camera.kind == "panorama" else camera


def checkpoint_camera(ck_meta: dict[str, Any], model: Any) -> Camera | None:
    """The camera a checkpoint was trained for, at its network's input size: a pose network's
    (``meta["camera"]``, default ``fov90``), ``None`` (the panorama) for a panorama network."""
    hw = getattr(model.config, "ground_hw", None)
    if hw is None:
        return None
    name = ck_meta.get("camera") or "fov90"
    base = Camera.from_name(str(name), size=tuple(hw))
    if getattr(base, "fov_range", None) is not None:  # trained on a range: its centre
        lo, hi = base.fov_range
        return Camera("pinhole", (lo + hi) / 2.0, tuple(hw))
    return base


def sized_camera(camera: Camera | None, model: Any) -> Camera | None:
    """A pinhole ``camera`` named without a size (``"fov90"``) at the pose network's input
    size; any other camera as it is."""
    hw = getattr(getattr(model, "config", None), "ground_hw", None)
    if camera is None or hw is None or tuple(camera.size) == tuple(hw):
        return camera
    return replace(camera, size=tuple(int(v) for v in hw))


def check_camera(
    camera: Camera | None, bins: int | None, model: Any, conf: dict[str, Any], dim: int
) -> None:
    """A :class:`UserError` unless the camera, the database (``bins`` heading bins of ``dim``
    columns each row), the network and the system fit together (module doc)."""
    system = conf["system"]
    pose_filter = system.get("filter") == "pose"
    if bins is not None:
        if camera is None:
            raise UserError(
                "the tile database was made by a pose network (one embedding per tile and "
                f"heading bin, K = {bins}), which takes pinhole images: give camera='fov90' (or "
                "the camera the drive was recorded with)"
            )
        if not pose_filter:
            raise UserError(
                f"system {system.get('name')!r} has a planar filter, but the tile database "
                f"holds {bins} heading bins per tile: use system rewag (or rewag-compass)"
            )
        cfg = getattr(model, "config", None)
        if cfg is not None and (int(cfg.headings), int(cfg.dim) * bins) != (bins, dim):
            raise UserError(
                f"the tile database holds {bins} heading bins of {dim // bins} dimensions, the "
                f"network {cfg.headings} of {cfg.dim}: use the checkpoint that made it"
            )
        if cfg is not None and tuple(camera.size) != tuple(cfg.ground_hw):
            raise UserError(
                f"camera {camera.name} of {tuple(camera.size)} pixels, but the network takes "
                f"{tuple(cfg.ground_hw)}: give Camera.from_name({camera.name!r}, "
                f"size={tuple(cfg.ground_hw)})"
            )
        return
    if pose_filter:
        raise UserError(
            f"system {system.get('name')!r} runs the pose filter, but the tile database has "
            "one north-up embedding per tile (a panorama network's): embed the tiles with a "
            "pose network (e.g. rewag-fov90), or use system wag"
        )
    if camera is not None and system.get("ground_view") != "camera":
        raise UserError(
            f"camera {camera.name} is a pinhole camera, but the network is a panorama network "
            "(its database has one north-up embedding per tile): use a pose network (e.g. "
            "checkpoint rewag-fov90, system rewag), or the fov-agnostic way (system "
            "fov-agnostic: the image stretched to the panorama network, the heading given)"
        )


def check_view(image: Any, camera: Camera) -> np.ndarray:
    """A pinhole image checked: ``(H, W, 3)`` uint8 RGB of the camera's size (a ValueError
    naming the size otherwise)."""
    image = check_panorama(image, "camera image")
    if tuple(image.shape[:2]) != tuple(camera.size):
        raise ValueError(
            f"camera image of {tuple(image.shape[:2])} pixels, but camera {camera.name} is "
            f"{tuple(camera.size)} (the network's input): render or crop the camera's image at "
            f"{camera.size[0]} x {camera.size[1]} pixels (a pinhole image is not resized: its "
            "field of view would change)"
        )
    return image


def body_step(odometry: Any, max_step_m: float) -> np.ndarray:
    """A camera localiser's ``(3,)`` float64 body-frame odometry ``(forward_m, left_m,
    dyaw_deg)``, checked: three finite numbers, at most ``max_step_m`` metres."""
    odo = np.asarray(odometry, dtype=np.float64).reshape(-1)
    if odo.shape == (2,):
        raise ValueError(
            f"odometry={odometry!r}: two numbers (east, north) are a panorama localiser's; a "
            "camera localiser takes body-frame odometry (forward_m, left_m, dyaw_deg): the "
            "move since the previous image in the camera's frame and the heading change"
        )
    if odo.shape != (3,) or not np.all(np.isfinite(odo)):
        raise ValueError(
            f"odometry must be three finite numbers (forward_m, left_m, dyaw_deg); got {odometry!r}"
        )
    if not np.hypot(odo[0], odo[1]) <= max_step_m:
        raise ValueError(
            f"odometry={odometry!r}: a step of {np.hypot(odo[0], odo[1]):.3g} m, more than "
            f"max_step_m={max_step_m:g}; give metres since the previous image, or raise "
            "max_step_m"
        )
    return odo


def camera_overrides(camera: Camera | None, overrides: dict[str, Any]) -> dict[str, Any]:
    """``overrides`` with the camera's name and mounting yaw as the configuration's ``camera``
    (those the caller set win), so a run's summary names the camera it saw."""
    if camera is None:
        return overrides
    cam = {"name": camera.name, "mount_yaw_deg": float(camera.mount_yaw_deg)}
    return {**overrides, "camera": {**cam, **(overrides.get("camera") or {})}}


def camera_preset(camera: Camera | None, experiments: Any) -> str:
    """The default experiment of a localiser: ``chicago-c1`` for the panorama,
    ``chicago-c1-<camera name>`` for a camera when there is one, else ``chicago-c1-fov90``."""
    if camera is None:
        return "chicago-c1"
    name = CAMERA_PRESET.format(name=camera.name)
    return name if name in experiments else DEFAULT_CAMERA_PRESET
