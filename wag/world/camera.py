"""Camera models of the street-level view: today's 360-degree panorama and a pinhole camera.

ReWAG (Downes et al., "Wide-Area Geolocalization with a Limited Field of View Camera in
Challenging Urban Environments", arXiv 2308.07432) replaces the panorama of the WAG paper by one
forward-facing camera of 60-90 degrees; this module describes both.

Conventions (shared by the whole project, issue 28):

* heading ``theta``: degrees clockwise from north (0 north, 90 east), as the panorama azimuth;
  the camera looks along ``heading + mount_yaw_deg``;
* **panorama** (``"pano"``): the north-aligned equirectangular image of
  :mod:`wag.world.panorama` (column ``c`` at azimuth ``360 c / W``, rows from ``+E`` to ``-E``);
  neither heading nor mounting yaw rotates it;
* **pinhole** (``"fov90"``, ``"fov72"``, ``"fovNN"``): a level camera with square pixels and
  horizontal field of view ``fov``, focal length ``f = (W / 2) / tan(fov / 2)`` pixels. Pixel
  ``(r, c)`` has image coordinates ``u = c + 0.5 - W/2`` (right) and ``v = H/2 - r - 0.5`` (up);
  its ray has azimuth ``heading + mount_yaw + atan2(u, f)`` and elevation
  ``atan2(v, hypot(f, u))`` (the ray ``K^-1 (c + 0.5, r + 0.5, 1)`` turned to the heading);
* ``"fov60-100"``: a training camera whose field of view is drawn uniformly per sample
  (:meth:`Camera.sample`); it renders nothing itself.

:func:`pinhole_from_panorama` reprojects a panorama into a pinhole image (bilinear), the cheap
way training makes limited-FOV images from the cached panorama pairs.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from wag.world import pmath as pm
from wag.world.panorama import pano_angles

#: default image size (H, W) per camera kind
PANO_SIZE = (32, 128)
PINHOLE_SIZE = (32, 32)
#: the elevation half-range of panoramas, ``render.pano_elevation_deg`` (degrees)
PANO_ELEVATION_DEG = 45.0

_FOV_RE = re.compile(r"^fov(\d+(?:\.\d+)?)$")
_RANGE_RE = re.compile(r"^fov(\d+(?:\.\d+)?)-(\d+(?:\.\d+)?)$")
_NAMES_HELP = "'pano', 'fovNN' (e.g. 'fov90', 'fov72') or a range 'fovA-B' (e.g. 'fov60-100')"


@dataclass(frozen=True)
class Camera:
    """A street-level camera (module doc for the conventions).

    Attributes:
        kind: ``"pinhole"`` or ``"panorama"``.
        fov_deg: horizontal field of view (degrees): in ``(0, 180)`` for a pinhole, 360 for the
            panorama (for a range camera the middle of the range).
        size: ``(H, W)`` pixels.
        mount_yaw_deg: the camera's yaw relative to the direction of travel (degrees, clockwise;
            0 = forward-facing); a panorama must keep 0.
        fov_range: ``(lo, hi)`` degrees for a training camera whose field of view is drawn per
            sample (:meth:`sample`); ``None`` for a fixed camera.
    """

    kind: str
    fov_deg: float
    size: tuple[int, int]
    mount_yaw_deg: float = 0.0
    fov_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("pinhole", "panorama"):
            raise ValueError(f"Camera kind must be 'pinhole' or 'panorama'; got {self.kind!r}")
        size = _check_size(self.size, self.kind)
        object.__setattr__(self, "size", size)
        fov, yaw = float(self.fov_deg), float(self.mount_yaw_deg)
        if not math.isfinite(yaw):
            raise ValueError(f"mount_yaw_deg must be a finite number of degrees; got {yaw}")
        object.__setattr__(self, "fov_deg", fov)
        object.__setattr__(self, "mount_yaw_deg", yaw)
        if self.kind == "panorama":
            if fov != 360.0 or yaw != 0.0 or self.fov_range is not None:
                raise ValueError(
                    "a panorama camera is the north-aligned 360-degree image: fov_deg must be "
                    f"360, mount_yaw_deg 0 and fov_range None; got fov_deg={fov}, "
                    f"mount_yaw_deg={yaw}, fov_range={self.fov_range}"
                )
            return
        _check_fov(fov, "fov_deg")
        if self.fov_range is not None:
            lo, hi = (float(v) for v in self.fov_range)
            _check_fov(lo, "fov_range[0]")
            _check_fov(hi, "fov_range[1]")
            if not lo < hi:
                raise ValueError(f"fov_range must be (lo, hi) with lo < hi; got {self.fov_range}")
            object.__setattr__(self, "fov_range", (lo, hi))

    @classmethod
    def from_name(cls, name: str, size: tuple[int, int] | None = None) -> Camera:
        """The camera called ``name`` (``"pano"``, ``"fovNN"``, ``"fovA-B"``), at ``size``
        (default: (32, 128) for the panorama, (32, 32) for a pinhole)."""
        if not isinstance(name, str):
            raise ValueError(f"camera name must be a string, {_NAMES_HELP}; got {name!r}")
        if name == "pano":
            return cls("panorama", 360.0, size or PANO_SIZE)
        if m := _FOV_RE.match(name):
            return cls("pinhole", float(m.group(1)), size or PINHOLE_SIZE)
        if m := _RANGE_RE.match(name):
            lo, hi = float(m.group(1)), float(m.group(2))
            return cls("pinhole", 0.5 * (lo + hi), size or PINHOLE_SIZE, fov_range=(lo, hi))
        raise ValueError(f"unknown camera {name!r}; use {_NAMES_HELP}")

    @property
    def name(self) -> str:
        """The name :meth:`from_name` reads back (size and mounting yaw are not part of it)."""
        if self.kind == "panorama":
            return "pano"
        if self.fov_range is not None:
            return f"fov{self.fov_range[0]:g}-{self.fov_range[1]:g}"
        return f"fov{self.fov_deg:g}"

    @property
    def focal_px(self) -> float:
        """Pinhole focal length ``(W / 2) / tan(fov / 2)`` (pixels)."""
        if self.kind != "pinhole":
            raise ValueError("focal_px is defined for a pinhole camera only; this is a panorama")
        return (self.size[1] / 2.0) / float(pm.tan(np.float64(math.radians(self.fov_deg) / 2.0)))

    def sample(self, rng: np.random.Generator) -> Camera:
        """A fixed camera: for a range camera one with ``fov_deg ~ U(fov_range)`` (one draw from
        ``rng``), else this camera itself (no draw)."""
        if self.fov_range is None:
            return self
        lo, hi = self.fov_range
        return replace(self, fov_deg=float(rng.uniform(lo, hi)), fov_range=None)

    def angles(
        self, heading_deg: float = 0.0, pano_elevation_deg: float = PANO_ELEVATION_DEG
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel ray directions: azimuth ``(W,)`` radians in ``[0, 2 pi)`` clockwise from
        north, and elevation ``(H, W)`` radians (module doc). A panorama ignores
        ``heading_deg`` (north-aligned; its rows span ``+-pano_elevation_deg``)."""
        H, W = self.size
        if self.kind == "panorama":
            az, el = pano_angles((H, W), pano_elevation_deg)
            return az, np.broadcast_to(el[:, None], (H, W)).copy()
        if self.fov_range is not None:
            raise ValueError(
                f"camera {self.name!r} has a field-of-view range: draw a fixed camera with "
                ".sample(rng) first"
            )
        heading = float(heading_deg)
        if not math.isfinite(heading):
            raise ValueError(f"heading_deg must be a finite number of degrees; got {heading_deg}")
        f = self.focal_px
        u = np.arange(W) + 0.5 - W / 2.0
        v = H / 2.0 - np.arange(H) - 0.5
        yaw = math.radians((heading + self.mount_yaw_deg) % 360.0)
        az = np.mod(yaw + pm.arctan2(u, np.full(W, f)), 2.0 * math.pi)
        el = pm.arctan2(np.broadcast_to(v[:, None], (H, W)), pm.hypot(f, u)[None, :])
        return az, el


def _check_size(size, kind: str) -> tuple[int, int]:
    """``(H, W)`` as ints: even ``H >= 2`` and ``W >= 4`` for a panorama, ``H, W >= 2`` for a
    pinhole."""
    try:
        H, W = (int(s) for s in size)
        ok = (H, W) == tuple(size)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"camera size must be a pair of ints (H, W); got {size!r}")
    if kind == "panorama" and (H < 2 or W < 4 or H % 2):
        raise ValueError(f"panorama size must be (H, W) with even H >= 2 and W >= 4; got {size}")
    if kind == "pinhole" and (H < 2 or W < 2):
        raise ValueError(f"pinhole size must be (H, W) with H >= 2 and W >= 2; got {size}")
    return H, W


def _check_fov(fov: float, what: str) -> None:
    if not (math.isfinite(fov) and 0.0 < fov < 180.0):
        raise ValueError(
            f"a pinhole {what} must be in (0, 180) degrees; got {fov} (use 'pano' for 360)"
        )


def pinhole_from_panorama(
    pano: np.ndarray,
    heading_deg,
    camera: Camera | Sequence[Camera],
    elevation_deg: float = PANO_ELEVATION_DEG,
) -> np.ndarray:
    """Reproject north-aligned equirectangular panoramas into pinhole images (bilinear).

    Each pinhole pixel's ray (:meth:`Camera.angles` at the heading) is looked up in the
    panorama at column ``az W / (2 pi)`` (circular: column ``W`` is column 0) and row
    ``(1 - el / E) H / 2 - 0.5`` (clamped to the first and last rows: rays steeper than
    ``+-E`` read the edge rows), with ``E = elevation_deg`` (``render.pano_elevation_deg``,
    45). This is how training makes limited-FOV views of the cached panorama pairs cheaply;
    :func:`wag.world.panorama.render_view` renders them exactly.

    Args:
        pano: ``(H, W, 3)`` or a batch ``(B, H, W, 3)``, uint8 or float.
        heading_deg: a heading (degrees clockwise from north) or ``(B,)`` headings.
        camera: a fixed pinhole :class:`Camera`, or ``B`` of them with one image size.
        elevation_deg: the panoramas' elevation half-range ``E`` (degrees).

    Returns:
        ``(h, w, 3)`` or ``(B, h, w, 3)``: uint8 (rounded) for uint8 input, else float32.
    """
    p = np.asarray(pano)
    single = p.ndim == 3
    if p.ndim not in (3, 4):
        raise ValueError(f"pano must be (H, W, 3) or (B, H, W, 3) images; got {p.shape}")
    p = p[None] if single else p
    heads, cams = _check_reprojection(p, heading_deg, camera, elevation_deg)
    B, H, W, _ = p.shape
    angles = [c.angles(float(h)) for c, h in zip(cams, heads, strict=True)]
    az = np.stack([a for a, _ in angles])  # (B, w)
    el = np.stack([e for _, e in angles])  # (B, h, w)
    col = az * (W / (2.0 * math.pi))
    row = np.clip((1.0 - el / math.radians(elevation_deg)) * (H / 2.0) - 0.5, 0.0, H - 1.0)
    c0 = np.floor(col).astype(np.int64)
    fc = (col - c0)[:, None, :, None]
    c0, c1 = c0 % W, (c0 + 1) % W
    r0 = np.minimum(np.floor(row).astype(np.int64), H - 2)
    fr = (row - r0)[..., None]
    b = np.arange(B)[:, None, None]
    top = p[b, r0, c0[:, None, :]] * (1.0 - fc) + p[b, r0, c1[:, None, :]] * fc
    bot = p[b, r0 + 1, c0[:, None, :]] * (1.0 - fc) + p[b, r0 + 1, c1[:, None, :]] * fc
    out = top * (1.0 - fr) + bot * fr
    if p.dtype == np.uint8:
        out = np.clip(np.rint(out), 0, 255).astype(np.uint8)
    else:
        out = out.astype(np.float32)
    return out[0] if single else out


def _check_reprojection(p: np.ndarray, heading_deg, camera, elevation_deg: float):
    """The ``(B,)`` headings and ``B`` cameras of :func:`pinhole_from_panorama` (batch ``p``),
    or a ValueError naming the bad argument."""
    if p.shape[-1] != 3 or p.shape[1] < 2 or p.shape[2] < 2:
        raise ValueError(
            f"pano must be (H, W, 3) or (B, H, W, 3) images, H, W >= 2; got {p.shape[1:]}"
        )
    if not (math.isfinite(elevation_deg) and 0.0 < elevation_deg <= 90.0):
        raise ValueError(f"elevation_deg must be in (0, 90]; got {elevation_deg}")
    B = p.shape[0]
    if np.ndim(heading_deg) != 0 and np.shape(heading_deg) != (B,):
        raise ValueError(
            f"heading_deg must be a number or shape ({B},); got {np.shape(heading_deg)}"
        )
    heads = np.broadcast_to(np.asarray(heading_deg, np.float64), (B,))
    cams = [camera] * B if isinstance(camera, Camera) else list(camera)
    if len(cams) != B or any(not isinstance(c, Camera) or c.kind != "pinhole" for c in cams):
        raise ValueError(f"camera must be one pinhole Camera or {B} of them; got {camera!r}")
    sizes = sorted({c.size for c in cams})
    if len(sizes) != 1:
        raise ValueError(f"the cameras must share one image size; got {sizes}")
    return heads, cams


def stretch_to(images: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """``(..., H, W, 3)`` images (one or a batch) resized to ``hw`` by nearest-pixel sampling:
    how a camera's image reaches a network made for another input (the ``fov-agnostic``
    system: a pinhole view stretched to the panorama network's input)."""
    images = np.asarray(images)
    h, w = images.shape[-3:-1]
    rows = (np.arange(hw[0]) * h) // hw[0]
    cols = (np.arange(hw[1]) * w) // hw[1]
    return np.ascontiguousarray(np.take(np.take(images, rows, axis=-3), cols, axis=-2))
