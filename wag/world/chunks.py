"""Compact storage of rasterised layers: one uint64 per pixel, unpacked only where read.

A chunk's four layers (``cls`` uint8, ``height`` float32, ``mat`` uint8, ``obj`` uint16, see
:mod:`wag.world.raster`) take 8 bytes per pixel however they are stored; packing them into one
uint64 word (:func:`pack_layers`) keeps them in one array, so a point look-up is one gather and a
window is one slice. The chunk cache of :class:`wag.world.World` holds only these packed arrays
and the car slots (:class:`PackedLayers`); the separate arrays are rebuilt on demand
(:meth:`PackedLayers.unpack`), exactly (the packing is lossless, height bits included).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from wag.world.raster import Layers


def pack_layers(
    cls: np.ndarray, height: np.ndarray, mat: np.ndarray, obj: np.ndarray
) -> np.ndarray:
    """One uint64 per pixel: float32 height bits << 32 | obj << 16 | mat << 8 | cls."""
    out = height.astype(np.float32).view(np.uint32).astype(np.uint64) << np.uint64(32)
    out |= obj.astype(np.uint64) << np.uint64(16)
    out |= mat.astype(np.uint64) << np.uint64(8)
    out |= cls.astype(np.uint64)
    return out


def unpack_layers(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`pack_layers`: ``cls, height, mat, obj``."""
    cls = (p & np.uint64(0xFF)).astype(np.uint8)
    mat = ((p >> np.uint64(8)) & np.uint64(0xFF)).astype(np.uint8)
    obj = ((p >> np.uint64(16)) & np.uint64(0xFFFF)).astype(np.uint16)
    height = (p >> np.uint64(32)).astype(np.uint32).view(np.float32)
    return cls, height, mat, obj


class PackedLayers:
    """:class:`wag.world.raster.Layers` stored compactly: ``packed`` ``(H, W)`` uint64
    (:func:`pack_layers`, read-only), the window's ``bounds`` and ``res`` and its ``cars``
    ``(K, 4)`` float64 parking slots."""

    def __init__(self, layers: Layers) -> None:
        self.packed = pack_layers(layers.cls, layers.height, layers.mat, layers.obj)
        self.packed.flags.writeable = False
        self.bounds = layers.bounds
        self.res = layers.res
        self.cars = layers.cars
        self.cars.flags.writeable = False

    @property
    def shape(self) -> tuple[int, int]:
        return self.packed.shape

    @property
    def nbytes(self) -> int:
        """Bytes held (packed layers and car slots)."""
        return int(self.packed.nbytes + self.cars.nbytes)

    def unpack(self) -> Layers:
        """The separate layers (fresh arrays, equal to the rasterised ones bit for bit)."""
        return Layers(*unpack_layers(self.packed), self.bounds, self.res, self.cars)


class LocalLayers:
    """A copied window of base-resolution layers, packed (see :meth:`World.local_layers`)."""

    def __init__(
        self, packed: np.ndarray, gr0: int, gc0: int, res: float, x0: float, y1: float
    ) -> None:
        self.packed = packed
        self.gr0, self.gc0, self.res, self.x0, self.y1 = gr0, gc0, res, x0, y1
        self._full: tuple | None = None

    def _layers(self) -> tuple:
        if self._full is None:
            self._full = unpack_layers(self.packed)
        return self._full

    cls = property(lambda self: self._layers()[0])
    height = property(lambda self: self._layers()[1])
    mat = property(lambda self: self._layers()[2])
    obj = property(lambda self: self._layers()[3])

    def index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Local row/column of points (clipped to the window)."""
        h, w = self.packed.shape
        r = np.floor((self.y1 - y) * (1.0 / self.res)).astype(np.int64) - self.gr0
        c = np.floor((x - self.x0) * (1.0 / self.res)).astype(np.int64) - self.gc0
        np.clip(r, 0, h - 1, out=r)
        np.clip(c, 0, w - 1, out=c)
        return r, c

    def at(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """``cls, height, mat, obj`` at points (nearest base pixel)."""
        r, c = self.index(x, y)
        return unpack_layers(self.packed[r, c])


class LRU:
    """A least-recently-used cache of at most ``maxsize`` entries."""

    def __init__(self, maxsize: int) -> None:
        self.maxsize = int(maxsize)
        self._items: OrderedDict = OrderedDict()

    def get_or_make(self, key: Any, make: Callable[[], Any]) -> Any:
        """The cached value of ``key``, or ``make()`` stored under it (evicting the oldest)."""
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        value = make()
        self._items[key] = value
        while len(self._items) > self.maxsize:
            self._items.popitem(last=False)
        return value

    def values(self) -> list:
        return list(self._items.values())

    def __len__(self) -> int:
        return len(self._items)

    def clear(self) -> None:
        self._items.clear()


def unique_rows_near(
    parts: list[np.ndarray], bounds: tuple[float, float, float, float], pad: float
) -> np.ndarray:
    """Rows ``x, y, ...`` of ``parts`` (``(K_i, 4)`` float64 car slots of overlapping chunks)
    with ``x0 - pad < x < x1 + pad`` and ``y0 - pad < y < y1 + pad``, duplicates removed,
    sorted like ``np.unique(..., axis=0)``: the rows are filtered before the (costly) unique, which
    gives the same rows in the same order as filtering after it."""
    rows = np.concatenate(parts) if parts else np.zeros((0, 4))
    keep = (
        (rows[:, 0] > bounds[0] - pad)
        & (rows[:, 0] < bounds[2] + pad)
        & (rows[:, 1] > bounds[1] - pad)
        & (rows[:, 1] < bounds[3] + pad)
    )
    return np.unique(rows[keep], axis=0)
