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
        self._by_x = np.argsort(self.cars[:, 0], kind="stable")
        self._x_sorted = self.cars[self._by_x, 0]

    @property
    def shape(self) -> tuple[int, int]:
        return self.packed.shape

    @property
    def nbytes(self) -> int:
        """Bytes held (packed layers and car slots)."""
        return int(self.packed.nbytes + self.cars.nbytes)

    def cars_between(self, x_lo: float, x_hi: float) -> np.ndarray:
        """The car slots with ``x_lo <= x <= x_hi`` (in no particular order)."""
        a = np.searchsorted(self._x_sorted, x_lo, side="left")
        b = np.searchsorted(self._x_sorted, x_hi, side="right")
        return self.cars[self._by_x[a:b]]

    def unpack(self) -> Layers:
        """The separate layers (fresh arrays, equal to the rasterised ones bit for bit)."""
        return Layers(*unpack_layers(self.packed), self.bounds, self.res, self.cars)


class LocalLayers:
    """Base-resolution layers of the square window of global pixels ``[gr0, gr0 + h)`` x
    ``[gc0, gc0 + h)`` (see :meth:`World.local_layers`), read from the chunks' packed layers in
    place: ``parts`` maps a chunk ``(ci, cj)`` to its ``(n, n)`` packed pixels (no margin), for
    every chunk the window overlaps. :meth:`at` gathers points straight from them; ``packed``
    (the window as one array) is assembled only when read."""

    def __init__(
        self,
        parts: dict[tuple[int, int], np.ndarray],
        n: int,
        gr0: int,
        gc0: int,
        h: int,
        res: float,
        x0: float,
        y1: float,
    ) -> None:
        self.parts, self.n, self.h = parts, int(n), int(h)
        self.gr0, self.gc0, self.res, self.x0, self.y1 = gr0, gc0, res, x0, y1
        self._packed: np.ndarray | None = None
        self._full: tuple | None = None

    @property
    def packed(self) -> np.ndarray:
        """``(h, h)`` uint64 packed layers of the window (assembled on first use)."""
        if self._packed is None:
            gr0, gc0, h, n = self.gr0, self.gc0, self.h, self.n
            out = np.empty((h, h), np.uint64)
            for (ci, cj), core in self.parts.items():
                r0, r1 = max(gr0, ci * n), min(gr0 + h, (ci + 1) * n)
                c0, c1 = max(gc0, cj * n), min(gc0 + h, (cj + 1) * n)
                out[r0 - gr0 : r1 - gr0, c0 - gc0 : c1 - gc0] = core[
                    r0 - ci * n : r1 - ci * n, c0 - cj * n : c1 - cj * n
                ]
            self._packed = out
        return self._packed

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
        r = np.floor((self.y1 - y) * (1.0 / self.res)).astype(np.int64) - self.gr0
        c = np.floor((x - self.x0) * (1.0 / self.res)).astype(np.int64) - self.gc0
        np.clip(r, 0, self.h - 1, out=r)
        np.clip(c, 0, self.h - 1, out=c)
        return r, c

    def packed_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Packed layers at points (nearest base pixel, clipped to the window)."""
        r, c = self.index(x, y)
        r += self.gr0
        c += self.gc0
        n = self.n
        if len(self.parts) == 1:
            ((ci, cj), core), *_ = self.parts.items()
            return core[r - ci * n, c - cj * n]
        out = np.empty(r.shape, np.uint64)
        ci, cj = r // n, c // n
        for (a, b), core in self.parts.items():
            sel = (ci == a) & (cj == b)
            out[sel] = core[r[sel] - a * n, c[sel] - b * n]
        return out

    def at(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """``cls, height, mat, obj`` at points (nearest base pixel)."""
        return unpack_layers(self.packed_at(x, y))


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

    def clear(self) -> None:
        self._items.clear()


def unique_rows(rows: np.ndarray) -> np.ndarray:
    """``np.unique(rows, axis=0)`` for ``(K, C)`` float rows free of NaN and of negative zeros
    (sorted lexicographically, one copy of each row), without its fixed cost on a few rows."""
    if len(rows) < 2:
        return rows.copy()
    s = rows[np.lexsort(rows.T[::-1])]
    return s[np.r_[True, (s[1:] != s[:-1]).any(axis=1)]]


def unique_cars_near(
    chunks: list[PackedLayers], bounds: tuple[float, float, float, float], pad: float
) -> np.ndarray:
    """Car slots of overlapping ``chunks`` with ``x0 - pad < x < x1 + pad`` and
    ``y0 - pad < y < y1 + pad``, duplicates (slots in the chunks' shared margins) removed, sorted
    like ``np.unique(..., axis=0)``. The same rows as ``np.unique`` of all the chunks' slots,
    filtered after; filtering first (a sorted look-up in x, then the exact test) is much cheaper."""
    x0, y0, x1, y1 = bounds
    rows = np.concatenate(
        [np.zeros((0, 4))] + [c.cars_between(x0 - pad - 1.0, x1 + pad + 1.0) for c in chunks]
    )
    keep = ((rows[:, 0] > x0 - pad) & (rows[:, 0] < x1 + pad) & (rows[:, 1] > y0 - pad)) & (
        rows[:, 1] < y1 + pad
    )
    return unique_rows(rows[keep])
