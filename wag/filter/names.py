"""Names and settings of the filters' schemes, without importing the filters (configuration
checks and ``--help`` need no torch or scipy)."""

from __future__ import annotations

import numbers

#: The resampling schemes of :data:`wag.filter.resampling.RESAMPLERS` (a test keeps them equal).
RESAMPLER_NAMES = ("multinomial", "residual", "stratified", "systematic")
#: Default cells per tile side of the grid filter (a quarter tile: 15 m cells on 60 m tiles).
CELLS_PER_TILE = 4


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
