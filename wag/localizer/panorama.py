"""A camera's panorama made into the network's input: checked, rolled north-up, resized.

Conventions (those of :mod:`wag.world.panorama`, which the networks were trained on): a
panorama is an ``(H, W, 3)`` uint8 RGB equirectangular image covering 360 degrees of azimuth;
in a *north-aligned* one, column ``c`` looks at azimuth ``360 c / W`` degrees clockwise from
north. A robot's camera faces wherever the robot does: ``heading_deg`` is the azimuth (degrees
clockwise from north) that column 0 of the given panorama looks at. The panorama is rolled by
``round(heading_deg * W / 360)`` columns (at its own resolution, before resizing: a whole column
of a 2048-pixel panorama is 0.18 degrees) so that column 0 faces north, then resized to the
network's ``(H, W)``: each output pixel the mean of the input pixels it covers (PIL's box
filter; bilinear when enlarging), not at all when it already has that size, so an exported
drive's panoramas reach the network unchanged.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from PIL import Image

from wag.errors import UserError


def check_panorama(image: Any, what: str = "panorama") -> np.ndarray:
    """``image`` as an ``(H, W, 3)`` uint8 array; a wrong type, dtype, rank or channel count
    raises ``ValueError`` naming ``what`` and saying what it must be."""
    if not isinstance(image, np.ndarray):
        raise ValueError(
            f"{what} must be an (H, W, 3) uint8 numpy array (RGB); got {type(image).__name__}"
        )
    if image.dtype != np.uint8:
        raise ValueError(
            f"{what} must be uint8 (0-255 RGB); got dtype {image.dtype}: convert it, e.g. "
            "np.clip(x * 255, 0, 255).astype(np.uint8) for floats in [0, 1]"
        )
    if image.ndim != 3 or image.shape[2] != 3:
        channels = image.shape[2] if image.ndim == 3 else "no channel axis"
        raise ValueError(
            f"{what} must be (H, W, 3) RGB; got shape {image.shape} ({channels} channels): "
            "drop an alpha channel with image[..., :3], colour a grey image first"
        )
    if image.shape[0] < 2 or image.shape[1] < 4:
        raise ValueError(f"{what} of shape {image.shape} is too small for a panorama")
    return image


def north_up(image: np.ndarray, heading_deg: float | None) -> np.ndarray:
    """Roll ``(H, W, 3)`` so that column 0 faces north, given the azimuth ``heading_deg`` that
    its column 0 faces (``None``: already north-aligned, returned as it is)."""
    if heading_deg is None:
        return image
    h = float(heading_deg)
    if not math.isfinite(h):
        raise ValueError(f"heading_deg must be a finite number of degrees; got {heading_deg!r}")
    shift = round(h * image.shape[1] / 360.0) % image.shape[1]
    return image if shift == 0 else np.roll(image, shift, axis=1)


def resize_panorama(image: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """``(H, W, 3)`` uint8 resized to ``hw = (h, w)``: the mean over each output pixel's area
    when shrinking (PIL's box filter), bilinear when enlarging; unchanged if equal."""
    h, w = int(hw[0]), int(hw[1])
    if image.shape[:2] == (h, w):
        return image
    down = h <= image.shape[0] and w <= image.shape[1]
    filt = Image.Resampling.BOX if down else Image.Resampling.BILINEAR
    out = Image.fromarray(np.ascontiguousarray(image)).resize((w, h), resample=filt)
    return np.array(out)  # writable (torch.from_numpy warns on a read-only array)


def prepare_panorama(
    image: Any, hw: tuple[int, int], heading_deg: float | None = None, what: str = "panorama"
) -> np.ndarray:
    """The network's ``(h, w, 3)`` uint8 north-aligned input from a camera panorama (module
    doc): checked, rolled by ``heading_deg``, resized to ``hw``."""
    return resize_panorama(north_up(check_panorama(image, what), heading_deg), hw)


def read_image(
    path: Any, where: str = "", at_least_hw: tuple[int, int] | None = None
) -> np.ndarray:
    """Decode an image to ``(H, W, 3)`` uint8 RGB: a file (PNG, JPEG, anything PIL reads), the
    encoded bytes of one (a ROS ``sensor_msgs/CompressedImage``'s data), a decoded ``(H, W,
    3)`` uint8 array, or a lazy image (:class:`LazyImage`: a recorded bag's message, read when
    it is needed) whose ``load()`` gives one of those.

    ``at_least_hw``: a JPEG is decoded at the smallest of 1/1, 1/2, 1/4 or 1/8 scale that still
    holds ``(h, w)`` pixels (the DCT's own downscaling, PIL's ``draft``: a 2048-pixel panorama
    meant for a 128-pixel network input decodes about ten times faster); other formats in full.
    A missing file, one PIL cannot read, or a grey image is a :class:`UserError` naming the
    image (and ``where``, e.g. ``"drive.csv:7: "``)."""
    return _open(path, where, decode=True, at_least_hw=at_least_hw)


def probe_image(path: Any, where: str = "") -> None:
    """Check that PIL knows the image's format and that it is in colour, reading its header only
    (the errors of :func:`read_image`; an image cut short is found when it is decoded)."""
    _open(path, where, decode=False)


@runtime_checkable
class LazyImage(Protocol):
    """An image read when it is needed (a recorded bag's message, :mod:`wag.localizer.bag`):
    ``name`` says which in messages, ``load()`` gives its encoded bytes or its ``(H, W, 3)``
    uint8 RGB array."""

    name: str

    def load(self) -> bytes | np.ndarray: ...


def image_name(image: Any) -> str:
    """How an error names an image: a file's path, a lazy image's ``name``, else its kind."""
    if isinstance(image, (str, Path)):
        return str(image)
    if isinstance(image, LazyImage):
        return str(image.name)
    return "(encoded bytes)" if isinstance(image, (bytes, bytearray, memoryview)) else "(array)"


def _open(
    src: Any, where: str, decode: bool, at_least_hw: tuple[int, int] | None = None
) -> np.ndarray | None:
    name = image_name(src)
    if isinstance(src, LazyImage):
        src = src.load()
    if isinstance(src, np.ndarray):
        try:
            return check_panorama(src, f"image {name}")
        except ValueError as exc:
            raise UserError(f"{where}{exc}") from None
    if isinstance(src, (bytes, bytearray, memoryview)):
        stream: Any = io.BytesIO(bytes(src))
    else:
        stream = Path(src)
        if not stream.is_file():
            raise UserError(f"{where}image {stream}: no such file")
    try:
        with Image.open(stream) as im:
            if im.mode in ("1", "L", "LA", "I", "I;16", "F"):
                raise UserError(
                    f"{where}image {name} is grey (PIL mode {im.mode}); the network needs "
                    "colour RGB panoramas"
                )
            if not decode:
                return None
            if at_least_hw is not None and im.format == "JPEG":
                im.draft("RGB", (int(at_least_hw[1]), int(at_least_hw[0])))
            return np.array(im.convert("RGB"))
    except UserError:
        raise
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        why = " ".join(str(exc).split())
        fix = "replace the file" if isinstance(stream, Path) else "record it again or drop it"
        raise UserError(f"{where}image {name} cannot be read ({why}); {fix}") from None
