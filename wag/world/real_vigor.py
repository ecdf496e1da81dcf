"""One VIGOR city (Chicago by default) opened as a world: its aerial images as the tile database.

VIGOR's aerial images of a city lie on a regular lattice with a stride of half their footprint
(so that every panorama falls in four of them: one positive, three semi-positives). The world's
tiles are the lattice points of even row and column, so each tile is one whole aerial image
(``tile_m = 640 * m_per_px``, 71.2 m in Chicago, the scale the network was trained at) and the
tiles abut. ``tile_m`` can be set to the stride instead (each tile the central half of an image).
Lattice rows and columns come from rounding the centres' offsets to the stride; a tile whose
image is missing renders as zeros and is left out of :meth:`VigorWorld.tile_indices_of_split`.
Panoramas are the city's (``pano_label_balanced.txt``) at their file-name locations.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numpy as np
from PIL import Image
from scipy.spatial import cKDTree

from wag.data.manifest import data_root
from wag.data.vigor import (
    GET_VIGOR,
    NORTH_COL_FRAC,
    SAT_PX,
    SPLIT_FILES,
    VigorCity,
    VigorDataset,
    parse_sat_name,
    read_image,
    read_split,
)
from wag.geo import TileGrid
from wag.world.real import RealWorldError, TileWorldMixin, nearest_panorama

HOW = "the VIGOR city has no panorama there"


class VigorWorld(TileWorldMixin):
    """A VIGOR city as a world (see the module docstring).

    Args:
        root: the VIGOR folder (``<City>/``, ``splits/``).
        city: one of :data:`wag.data.vigor.CITIES`.
        tile_m: tile side in metres: ``None`` = one whole aerial image; the lattice stride
            (half an image) is the only other valid value.
    """

    def __init__(self, root: str | Path, city: str = "Chicago", tile_m: float | None = None):
        self.root = Path(root)
        if not (self.root / "splits").is_dir():
            raise RealWorldError(
                f"vigor:{root}: no VIGOR folder there ({self.root / 'splits'} is missing); "
                f"{GET_VIGOR}"
            )
        self.city = VigorCity(self.root, city)
        self.frame = self.city.frame
        self.footprint_m = SAT_PX * self.city.m_per_px
        self.stride_m = self.footprint_m / 2
        sat_xy = self.frame.xy_of_latlon(
            np.array([parse_sat_name(s) for s in self.city.satellites])
        )
        tile_m = self._check_lattice(city, sat_xy, tile_m)
        self.grid, self.tile_sat = _tile_lattice(sat_xy, tile_m, self.stride_m)
        self.sat_xy = sat_xy
        self.name, self.preset, self.seed = f"vigor:{city}", f"vigor-{city}", 0
        digest = hashlib.sha256(
            ("\n".join(self.city.satellites) + f"|{tile_m:.6f}").encode()
        ).hexdigest()[:12]
        self.version = f"vigor-{city}-{digest}"
        self.config = {
            "root": str(self.root),
            "city": city,
            "tile_m": tile_m,
            "m_per_px": self.city.m_per_px,
        }
        self._map_cache_dir = data_root() / "cache" / "real" / self.version
        self.split_regions = {"test": [self.grid.bounds]}  # split -> boxes, as wag.world.World
        recs = read_split(
            self.city.split_dir / SPLIT_FILES["cross"]["test"], city
        )  # every panorama of the city
        self.pano_xy = self.frame.xy_of_latlon(np.array([r.pano_latlon for r in recs])).reshape(
            -1, 2
        )
        self.pano_paths = [self.root / city / "panorama" / r.pano for r in recs]

    def _check_lattice(self, city: str, sat_xy: np.ndarray, tile_m: float | None) -> float:
        """The tile side (``None``: one whole image), checked to be the footprint or the stride,
        and the images ``sat_xy`` checked to lie on a lattice of the stride."""
        tile_m = self.footprint_m if tile_m is None else float(tile_m)
        if not (np.isclose(tile_m, self.footprint_m) or np.isclose(tile_m, self.stride_m)):
            raise RealWorldError(
                f"tile_m for VIGOR {city} must be {self.footprint_m:.2f} (one image) or "
                f"{self.stride_m:.2f} (the lattice stride); got {tile_m}"
            )
        if len(sat_xy) > 1:
            spacing = float(np.median(cKDTree(sat_xy).query(sat_xy, k=2)[0][:, 1]))
            if abs(spacing / self.stride_m - 1) > 0.05:
                raise RealWorldError(
                    f"VIGOR {city}: the aerial images are not on a lattice of half their footprint "
                    f"(median spacing {spacing:.1f} m, expected {self.stride_m:.1f} m); check "
                    f"{self.city.split_dir / 'satellite_list.txt'}"
                )
        return tile_m

    @functools.lru_cache(maxsize=64)  # noqa: B019 - a world lives as long as its cache should
    def _sat_image(self, k: int) -> Image.Image:
        path = self.root / self.city.name / "satellite" / self.city.satellites[k]
        return Image.fromarray(
            read_image(path, None, f"{self.city.split_dir / 'satellite_list.txt'}:{k + 1}")
        )

    def _crop(self, k: int, center_xy: np.ndarray, footprint_m: float, size_px: int) -> np.ndarray:
        """Window of satellite ``k`` centred on ``center_xy`` (clamped inside the image)."""
        im = self._sat_image(k)
        px_per_m = im.width / self.footprint_m
        half = footprint_m * px_per_m / 2
        if half > im.width / 2 + 1e-6:
            raise RealWorldError(
                f"a {footprint_m} m window is wider than a VIGOR aerial image "
                f"({self.footprint_m:.1f} m)"
            )
        dx, dy = (np.asarray(center_xy, dtype=np.float64) - self.sat_xy[k]) * px_per_m
        cx = float(np.clip(im.width / 2 + dx, half, im.width - half))
        cy = float(np.clip(im.height / 2 - dy, half, im.height - half))
        out = im.resize(
            (size_px, size_px),
            Image.Resampling.BILINEAR,
            box=(cx - half, cy - half, cx + half, cy + half),
        )
        return np.asarray(out, dtype=np.uint8)

    def render_tile(self, i: int, j: int, size_px: int = 64) -> np.ndarray:
        """``(S, S, 3)`` uint8 north-up image of tile ``(i, j)`` (zeros where VIGOR has no
        image)."""
        if not (0 <= i < self.grid.rows and 0 <= j < self.grid.cols):
            raise RealWorldError(
                f"tile ({i}, {j}) is off the {self.grid.rows} x {self.grid.cols} grid "
                f"of {self.name}"
            )
        k = int(self.tile_sat[i * self.grid.cols + j])
        if k < 0:
            return np.zeros((size_px, size_px, 3), np.uint8)
        return self._crop(k, self.grid.center_xy(np.array([i, j])), self.grid.tile_m, size_px)

    def render_aerial(
        self, center_xy: np.ndarray, footprint_m: float, size_px: int, capture: str = "aerial"
    ) -> np.ndarray:
        """``(S, S, 3)`` uint8 window cut from the VIGOR image whose centre is nearest
        ``center_xy``."""
        if capture != "aerial":
            raise RealWorldError(f"VIGOR has one capture, 'aerial'; got {capture!r}")
        k = int(
            np.argmin(np.max(np.abs(self.sat_xy - np.asarray(center_xy).reshape(1, 2)), axis=1))
        )
        return self._crop(k, center_xy, footprint_m, size_px)

    def test_tile_indices(self) -> np.ndarray:
        return self.tile_indices_of_split("test")

    def tile_indices_of_split(self, split: str) -> np.ndarray:
        """Flat indices of the tiles that have an image (a VIGOR world is all test)."""
        if split not in ("test", "all"):
            raise RealWorldError(
                f"a VIGOR world is a localisation database: split 'test'; got {split!r}"
            )
        return np.flatnonzero(self.tile_sat >= 0).astype(np.int64)

    def render_panorama(
        self,
        xy: np.ndarray,
        size: tuple[int, int] = (64, 256),
        capture: int = 0,
        tol_m: float = 2.0,
    ) -> np.ndarray:
        """``(H, W, 3)`` uint8 VIGOR panorama nearest ``xy`` (within ``tol_m``), resized, north at
        column 0."""
        del capture
        return nearest_panorama(
            self.pano_xy, self.pano_paths, xy, size, tol_m, self.name, HOW, NORTH_COL_FRAC
        )

    def sample_street_xy(self, n: int, rng: np.random.Generator, split: str = "test") -> np.ndarray:
        """``(n, 2)`` float64 metres: panorama locations on tiles with an image, drawn with
        replacement."""
        idx = self.grid.index_of_xy(self.pano_xy)
        ok = np.flatnonzero((idx >= 0) & (self.tile_sat[np.maximum(idx, 0)] >= 0))
        if not len(ok):
            raise RealWorldError(f"{self.name}: no panorama lies on a tile with an image")
        return self.pano_xy[ok[rng.integers(0, len(ok), size=n)]]

    def route(self, name: str):
        raise RealWorldError(
            f"VIGOR has no routes ({name!r} asked); localise along fetched routes "
            "(wag data fetch-panoramas) or build one from VigorWorld.pano_xy"
        )

    def pair_dataset(
        self,
        split: str,
        n: int,
        aerial_px: int = 64,
        pano_size: tuple[int, int] = (64, 256),
        seed: int = 0,
        **kwargs,
    ) -> VigorDataset:
        """The city's same-area VIGOR split (``train``, else ``test``) at the given sizes."""
        ds = VigorDataset(
            self.root,
            "train" if split == "train" else "test",
            "same",
            cities=[self.city.name],
            ground_size=tuple(pano_size),
            aerial_size=aerial_px,
            seed=seed,
        )
        if n > len(ds):
            raise RealWorldError(f"{self.name} {split}: {n} pairs asked, the split has {len(ds)}")
        return ds


def _tile_lattice(
    sat_xy: np.ndarray, tile_m: float, stride_m: float
) -> tuple[TileGrid, np.ndarray]:
    """The tile grid over the images at ``sat_xy`` (on a lattice of ``stride_m``), a tile per
    ``tile_m / stride_m`` lattice points, and the satellite index of each tile (-1: none)."""
    step = int(round(tile_m / stride_m))  # lattice points per tile: 2 or 1
    lo = sat_xy.min(axis=0)
    lat_idx = np.rint((sat_xy - lo) / stride_m).astype(
        np.int64
    )  # (N, 2) column (east), row (north)
    keep = (lat_idx % step == 0).all(axis=1)
    cols = int(lat_idx[:, 0].max()) // step + 1
    rows = int(lat_idx[:, 1].max()) // step + 1
    origin = (lo[0] - tile_m / 2, lo[1] - tile_m / 2)
    grid = TileGrid(origin, tile_m, rows, cols)
    tile_sat = np.full(grid.n_tiles, -1, np.int64)  # satellite index of each tile
    ij_rows = rows - 1 - lat_idx[keep, 1] // step  # row 0 is the north edge
    flat = ij_rows * cols + lat_idx[keep, 0] // step
    tile_sat[flat] = np.flatnonzero(keep)
    return grid, tile_sat
