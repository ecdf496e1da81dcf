"""Names and settings of the filters' schemes, without importing the filters (configuration
checks and ``--help`` need no torch or scipy)."""

from __future__ import annotations

import numbers

#: The resampling schemes of :data:`wag.filter.resampling.RESAMPLERS` (a test keeps them equal).
RESAMPLER_NAMES = ("multinomial", "residual", "stratified", "systematic")
#: Default cells per tile side of the grid filter (a quarter tile: 15 m cells on 60 m tiles).
CELLS_PER_TILE = 4
#: Bytes a particle of :class:`wag.filter.ParticleFilter` costs: its preallocated buffers (126
#: bytes, measured with tracemalloc) and a step's peak with a few kept records (about 180),
#: rounded up. A particle count whose total exceeds this machine's memory is refused before
#: anything is allocated (:func:`wag.memory.too_big`).
BYTES_PER_PARTICLE = 200


def filter_bytes(n_particles: int) -> int:
    """The memory a particle filter of ``n_particles`` needs, bytes (an estimate)."""
    return BYTES_PER_PARTICLE * int(n_particles)


def cells_per_tile(tile_m: float, cell_m: float | None) -> int:
    """Whole cells per tile side for a requested cell size in metres (``None``: a quarter tile).

    Raises ``ValueError`` unless ``cell_m`` divides ``tile_m`` into a whole number of cells."""
    if cell_m is None:
        return CELLS_PER_TILE
    if isinstance(cell_m, bool) or not isinstance(cell_m, numbers.Real) or not cell_m > 0:
        raise ValueError(f"cell_m must be a positive number of metres or None; got {cell_m!r}")
    k = tile_m / float(cell_m)
    if round(k) < 1 or abs(k - round(k)) > 1e-9 * k:
        raise ValueError(
            f"cell_m={cell_m!r} must divide the {tile_m:g} m tile into whole cells; "
            f"use e.g. {tile_m / 2:g}, {tile_m / 4:g} or {tile_m / 8:g}"
        )
    return int(round(k))
