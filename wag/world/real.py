"""A real area (fetched Static Maps tiles + Street View routes) opened as a world.

``RealWorld.open(path)`` reads the cache written by ``wag data fetch-tiles`` and
``wag data fetch-panoramas`` (layout in :mod:`wag.data.fetch_tiles` and
:mod:`wag.data.fetch_pano`) and offers the parts of the world interface that make sense for
fetched data: the tile grid and local frame, tiles (each served image centre-cropped to its
tile's footprint, resized), aerial windows and the whole-area map from the mosaic, routes and
their panoramas. The grid is the fetched window of the area's grid, so every tile of the world
is on disk. Training pairs need imagery around arbitrary ground points, which a tile cache does
not have: train on VIGOR (:class:`wag.data.vigor.VigorDataset`) instead.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from wag.data.manifest import data_root
from wag.geo import LocalFrame, TileGrid
from wag.io import atomic_path
from wag.world.routes import Route

FETCH_TILES = "wag data fetch-tiles AREA --key-env VAR"
FETCH_PANOS = "wag data fetch-panoramas AREA --route FILE --key-env VAR"


class RealWorldError(ValueError):
    """A real area is missing, incomplete, or asked for something it does not have."""


class PairsNotAvailable(RealWorldError, NotImplementedError):
    """A tile cache cannot render training pairs."""


@dataclass(frozen=True)
class RealRoute(Route):
    """A fetched route: :class:`wag.world.Route` (``xy`` = the panoramas' snapped locations,
    ``path_xy`` = the same points, ``spacing_m`` their mean spacing, ``length_m`` the polyline's
    length) plus ``latlon`` ``(T, 2)`` float64 degrees and the ``T`` panorama paths ``panos``."""

    latlon: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    panos: tuple[Path, ...] = ()


def resolve_area(spec: str | Path) -> Path:
    """``"real:NAME"`` or ``"NAME"`` (a folder under ``$WAG_DATA/real``), or a path (anything with a
    ``/``, or starting with ``.`` or ``~``) -> the area folder."""
    s = str(spec)
    s = s[len("real:") :] if s.startswith("real:") else s
    if "/" in s or s.startswith((".", "~")):
        return Path(s).expanduser()
    return data_root() / "real" / s


class TileWorldMixin:
    """``iter_tiles`` and ``render_map`` for any world with ``grid``, ``version``, ``preset``,
    ``render_tile(i, j, size_px)`` and ``_map_cache_dir``."""

    def iter_tiles(
        self, size_px: int = 64, indices: np.ndarray | None = None, batch: int = 256
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Yield ``(flat_indices (B,) int64, images (B, S, S, 3) uint8)`` in the order of
        ``indices``."""
        idx = (
            np.arange(self.grid.n_tiles) if indices is None else np.asarray(indices, dtype=np.int64)
        )
        for start in range(0, len(idx), batch):
            flat = idx[start : start + batch]
            ij = self.grid.ij_of_index(flat)
            yield flat, np.stack([self.render_tile(int(i), int(j), size_px) for i, j in ij])

    def render_map(self, size_px: int = 1024, progress: bool = True) -> np.ndarray:
        """North-up mosaic of the whole grid, longest side ``size_px`` (<= 4096), cached on disk."""
        if not 1 <= size_px <= 4096:
            raise RealWorldError(f"render_map size_px must be in [1, 4096]; got {size_px}")
        rows, cols = self.grid.rows, self.grid.cols
        path = self._map_cache_dir / f"map-{self.version}-{size_px}.png"
        if path.is_file():
            return np.asarray(Image.open(path).convert("RGB"))
        s = max(1, int(np.ceil(size_px / max(rows, cols))))
        canvas = np.zeros((rows * s, cols * s, 3), np.uint8)
        for flat, imgs in tqdm(
            self.iter_tiles(s, batch=cols),
            total=rows,
            desc=f"map {self.preset}",
            unit="row",
            disable=not progress,
        ):
            for f, img in zip(flat, imgs):
                i, j = divmod(int(f), cols)
                canvas[i * s : (i + 1) * s, j * s : (j + 1) * s] = img
        k = size_px / max(rows * s, cols * s)
        im = Image.fromarray(canvas).resize(
            (max(1, round(cols * s * k)), max(1, round(rows * s * k))), Image.Resampling.BILINEAR
        )
        with atomic_path(path) as tmp:
            im.save(tmp, format="PNG")
        return np.asarray(im)


class RealWorld(TileWorldMixin):
    """Fetched imagery of an area as a world (see the module docstring)."""

    def __init__(self, area_dir: Path, meta: dict):
        self.area_dir = Path(area_dir)
        self.meta = meta
        self.name = f"real:{meta['area']}"
        self.preset = meta["area"]
        self.seed = 0
        self.config = meta
        self.frame = LocalFrame(meta["frame"]["lat0_deg"], meta["frame"]["lon0_deg"])
        full = TileGrid.from_dict(meta["grid"])
        self.i0, i1, self.j0, j1 = meta["window"]
        x_min, _, _, y_max = full.bounds
        self.full_grid = full
        self.grid = TileGrid(
            (x_min + self.j0 * full.tile_m, y_max - i1 * full.tile_m),
            full.tile_m,
            i1 - self.i0,
            j1 - self.j0,
        )
        ident = {
            k: meta[k] for k in ("area", "frame", "grid", "window", "zoom", "image_px", "scale")
        }
        self.version = (
            f"real-{meta['area']}-"
            f"{hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]}"
        )
        self._routes = self._load_routes()
        self._map_cache_dir = self.area_dir / "cache"
        self.split_regions = {"test": [self.grid.bounds]}  # split -> boxes, as wag.world.World

    # -- opening --------------------------------------------------------------------------------
    @classmethod
    def open(cls, spec: str | Path, check: bool = True) -> RealWorld:
        """Open an area folder (or ``real:NAME``); ``check`` verifies every tile is cached."""
        area_dir = resolve_area(spec)
        meta_path = area_dir / "tiles.json"
        if not meta_path.is_file():
            raise RealWorldError(
                f"real area {spec}: {meta_path} does not exist (no fetched area there); "
                f"fetch it first with {FETCH_TILES}"
            )
        meta = json.loads(meta_path.read_text())
        if meta.get("format") != "wag-real-tiles":
            raise RealWorldError(
                f"{meta_path} is not a wag tile cache (format {meta.get('format')!r})"
            )
        world = cls(area_dir, meta)
        if check:
            missing = [ij for ij in world.file_indices() if not world.tile_file(*ij).is_file()]
            if missing or not meta.get("complete", False):
                raise RealWorldError(
                    f"{area_dir}: {len(missing)} of {world.grid.n_tiles} tiles are not cached "
                    f"(first: {missing[:3]}); rerun {FETCH_TILES} to resume the fetch"
                )
        return world

    def file_indices(self) -> list[tuple[int, int]]:
        """The ``(fi, fj)`` tile-file indices of the window (the full grid's rows and columns),
        row by row."""
        return [
            (self.i0 + i, self.j0 + j) for i in range(self.grid.rows) for j in range(self.grid.cols)
        ]

    def tile_file(self, fi: int, fj: int) -> Path:
        """The cached image of tile ``(fi, fj)`` of the full grid (:meth:`file_indices`)."""
        return self.area_dir / "tiles" / f"{fi}_{fj}.png"

    # -- tiles ----------------------------------------------------------------------------------
    @functools.lru_cache(maxsize=64)  # noqa: B019 - a world lives as long as its cache should
    def _served(self, i: int, j: int) -> Image.Image:
        path = self.tile_file(self.i0 + i, self.j0 + j)
        try:
            with Image.open(path) as im:
                return im.convert("RGB")
        except (OSError, ValueError) as exc:
            raise RealWorldError(
                f"tile image {path} cannot be read ({exc}); delete it and rerun {FETCH_TILES}"
            ) from None

    def crop_box(self, i: int) -> tuple[float, float, float, float]:
        """``(left, top, right, bottom)`` served-pixel edges of the tile footprint for world row
        ``i``."""
        return tuple(self.meta["crop_box_px_by_row"][str(self.i0 + i)])

    def render_tile(self, i: int, j: int, size_px: int = 64) -> np.ndarray:
        """``(S, S, 3)`` uint8 north-up image of tile ``(i, j)`` (its exact footprint)."""
        if not (0 <= i < self.grid.rows and 0 <= j < self.grid.cols):
            raise RealWorldError(
                f"tile ({i}, {j}) is off the {self.grid.rows} x {self.grid.cols} grid "
                f"of {self.name}"
            )
        im = self._served(i, j).resize(
            (size_px, size_px), Image.Resampling.BILINEAR, box=self.crop_box(i)
        )
        return np.asarray(im, dtype=np.uint8)

    def render_aerial(
        self, center_xy: np.ndarray, footprint_m: float, size_px: int, capture: str = "aerial"
    ) -> np.ndarray:
        """``(S, S, 3)`` uint8 north-up window of the mosaic, ``footprint_m`` wide, centred on
        ``center_xy``.

        Every output pixel is sampled from the tile its centre falls in; pixels off the grid are 0.
        """
        if capture != "aerial":
            raise RealWorldError(f"a real area has one capture, 'aerial'; got {capture!r}")
        cx, cy = (float(v) for v in np.asarray(center_xy, dtype=np.float64).reshape(2))
        scale = size_px / float(footprint_m)
        x_lo, y_hi = cx - footprint_m / 2, cy + footprint_m / 2
        out = Image.new("RGB", (size_px, size_px))
        x_min, _, _, y_max = self.grid.bounds
        w = self.grid.tile_m
        edges = lambda a0: int(np.clip(np.ceil(a0 * scale - 0.5), 0, size_px))  # noqa: E731 - first pixel centre >= a0
        j_lo, j_hi = (
            int(np.floor((x_lo - x_min) / w)),
            int(np.floor((x_lo + footprint_m - x_min) / w)),
        )
        i_lo, i_hi = (
            int(np.floor((y_max - y_hi) / w)),
            int(np.floor((y_max - y_hi + footprint_m) / w)),
        )
        for i in range(max(i_lo, 0), min(i_hi, self.grid.rows - 1) + 1):
            for j in range(max(j_lo, 0), min(j_hi, self.grid.cols - 1) + 1):
                tx0, ty1 = x_min + j * w, y_max - i * w  # tile's west and north edges
                ox0, ox1 = edges(tx0 - x_lo), edges(tx0 + w - x_lo)
                oy0, oy1 = edges(y_hi - ty1), edges(y_hi - ty1 + w)
                if ox1 <= ox0 or oy1 <= oy0:
                    continue
                left, top, right, bottom = self.crop_box(i)
                # output pixel edges -> world metres -> served pixels (linear within one tile)
                sx0, sx1 = (
                    left + (x_lo + o / scale - tx0) / w * (right - left) for o in (ox0, ox1)
                )
                sy0, sy1 = (
                    top + (ty1 - (y_hi - o / scale)) / w * (bottom - top) for o in (oy0, oy1)
                )
                part = self._served(i, j).resize(
                    (ox1 - ox0, oy1 - oy0), Image.Resampling.BILINEAR, box=(sx0, sy0, sx1, sy1)
                )
                out.paste(part, (ox0, oy0))
        return np.asarray(out, dtype=np.uint8)

    # -- routes and panoramas -----------------------------------------------------------------
    def _load_routes(self) -> dict[str, RealRoute]:
        routes = {}
        for doc_path in sorted((self.area_dir / "routes").glob("*/route.json")):
            doc = json.loads(doc_path.read_text())
            ok = [p for p in doc["points"] if p["status"] == "OK"]
            xy = np.array([p["xy"] for p in ok], dtype=np.float64).reshape(-1, 2)
            steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
            routes[doc["name"]] = RealRoute(
                name=doc["name"],
                xy=xy,
                spacing_m=float(steps.mean()) if len(steps) else 0.0,
                length_m=float(steps.sum()),
                path_xy=xy.copy(),
                latlon=np.array([p["pano_latlon"] for p in ok]).reshape(-1, 2),
                panos=tuple(doc_path.parent / p["pano"] for p in ok),
            )
        return routes

    @property
    def route_names(self) -> list[str]:
        return sorted(self._routes)

    def route(self, name: str) -> RealRoute:
        if name not in self._routes:
            raise RealWorldError(
                f"{self.name} has no route {name!r}; fetched routes: {self.route_names}; "
                f"fetch one with {FETCH_PANOS}"
            )
        return self._routes[name]

    def _all_panos(self) -> tuple[np.ndarray, list[Path]]:
        xy = [r.xy for r in self._routes.values()]
        paths = [p for r in self._routes.values() for p in r.panos]
        return (np.concatenate(xy) if xy else np.zeros((0, 2))), paths

    def render_panorama(
        self,
        xy: np.ndarray,
        size: tuple[int, int] = (64, 256),
        capture: int = 0,
        tol_m: float = 2.0,
    ) -> np.ndarray:
        """``(H, W, 3)`` uint8 fetched panorama nearest ``xy`` (within ``tol_m`` metres),
        resized."""
        del capture  # one capture per fetched panorama
        all_xy, paths = self._all_panos()
        return nearest_panorama(all_xy, paths, xy, size, tol_m, self.name, FETCH_PANOS)

    def sample_street_xy(self, n: int, rng: np.random.Generator, split: str = "test") -> np.ndarray:
        """``(n, 2)`` float64 metres: fetched panorama locations on the grid, drawn with
        replacement."""
        self._check_split(split)
        all_xy, _ = self._all_panos()
        all_xy = all_xy[self.grid.contains(all_xy)] if len(all_xy) else all_xy
        if not len(all_xy):
            raise RealWorldError(
                f"{self.name} has no fetched panoramas on its grid; "
                f"fetch a route with {FETCH_PANOS}"
            )
        return all_xy[rng.integers(0, len(all_xy), size=n)]

    # -- splits -----------------------------------------------------------------------------------
    def _check_split(self, split: str) -> None:
        if split not in ("test", "all"):
            raise RealWorldError(
                f"a real area is a localisation database only: split 'test' (or 'all'); got "
                f"{split!r}. Train on VIGOR: wag train --data vigor --root PATH"
            )

    def test_tile_indices(self) -> np.ndarray:
        return self.tile_indices_of_split("test")

    def tile_indices_of_split(self, split: str) -> np.ndarray:
        """``(n_tiles,)`` int64: every tile (a real area is all test)."""
        self._check_split(split)
        return np.arange(self.grid.n_tiles, dtype=np.int64)

    def pair_dataset(self, split: str, n: int, **kwargs) -> None:
        raise PairsNotAvailable(
            f"{self.name} is a tile cache: it cannot render training pairs around arbitrary "
            "points. Train on VIGOR "
            "(wag train --data vigor --root PATH, wag.data.vigor.VigorDataset) "
            "and use this world for embedding and localisation"
        )


def nearest_panorama(
    all_xy: np.ndarray,
    paths: list[Path],
    xy: np.ndarray,
    size: tuple[int, int],
    tol_m: float,
    name: str,
    how: str,
    north_col_frac: float = 0.0,
) -> np.ndarray:
    """``(H, W, 3)`` uint8: the panorama of ``paths`` (at ``all_xy`` ``(N, 2)`` metres) nearest
    ``xy``, resized to ``size`` and rolled so that column 0 faces north (``north_col_frac``: where
    north is in the file); :class:`RealWorldError` if none lies within ``tol_m``."""
    if not len(all_xy):
        raise RealWorldError(f"{name} has no panoramas; {how}")
    d = np.linalg.norm(all_xy - np.asarray(xy, dtype=np.float64).reshape(1, 2), axis=1)
    k = int(np.argmin(d))
    if d[k] > tol_m:
        raise RealWorldError(
            f"no fetched panorama within {tol_m} m of {np.round(np.ravel(xy), 2).tolist()} in "
            f"{name} (nearest: {d[k]:.1f} m away); use a route's xy or fetch more"
        )
    try:
        with Image.open(paths[k]) as im:
            im = im.convert("RGB")
            if (im.height, im.width) != tuple(size):
                im = im.resize((int(size[1]), int(size[0])), Image.Resampling.BILINEAR)
            img = np.asarray(im, dtype=np.uint8)
    except OSError as exc:
        raise RealWorldError(f"panorama {paths[k]} cannot be read ({exc})") from None
    shift = int(round(north_col_frac * img.shape[1])) % img.shape[1]
    return np.roll(img, -shift, axis=1) if shift else img
