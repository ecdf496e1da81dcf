"""The tile database file: what ``wag embed WORLD CKPT --out tiles.npz`` writes and a
:class:`~wag.localizer.Localizer` loads.

Format ``wag-tile-database``, version :data:`FORMAT_VERSION` (1): a numpy ``.npz`` archive,
uncompressed, readable without pickle (``np.load(path, allow_pickle=False)``), holding

* ``embeddings``: ``(n_tiles, D)`` float32, L2-normalised aerial-branch embeddings of every tile
  in the grid's flat order (row ``i`` from the north, column ``j`` from the west, ``i * cols +
  j``);
* ``meta``: a 0-d unicode array, one JSON object:

  - ``format`` (``"wag-tile-database"``), ``format_version`` (int);
  - ``grid``: :meth:`wag.geo.TileGrid.to_dict` (origin, tile size in metres, rows, cols);
  - ``frame``: ``{"lat0_deg", "lon0_deg"}`` of the local east/north frame the grid lives in
    (:class:`wag.geo.LocalFrame`), or ``null``;
  - ``world``: ``{"name", "preset", "seed", "version", "key"}``, the world it was made from
    (a synthetic preset, ``real:AREA`` or ``vigor:ROOT:CITY``);
  - ``checkpoint``: ``{"name", "sha256", "weights_sha256"}``: the sha256 of the checkpoint file
    and of its weights (:func:`wag.nn.embed.model_identity`); a Localizer refuses a database
    whose ``sha256`` is not its checkpoint's;
  - ``model_config`` (:meth:`wag.nn.model.ModelConfig.to_dict`, or a pose network's
    :meth:`wag.nn.pose.PoseModelConfig.to_dict`, ``kind: pose``, whose ``(n_tiles, K * D)``
    rows hold ``K`` heading bins a tile), ``tile_px``, ``pano_hw`` (the network's ground input:
    a pose network's pinhole size), ``dim``, ``n_tiles``, ``embeddings_sha256`` (of the array's
    bytes, checked on load), ``wag_version``;
* ``map_png`` (optional): ``(n_bytes,)`` uint8, a PNG of the north-up map of the grid's extent
  (logged as ``world/map`` in Rerun).

The file is written atomically (:func:`wag.io.atomic_path`). A reader refuses a newer
``format_version``, any file whose arrays disagree with ``meta``, and embeddings that are not
finite (even when their sha256 matches: the file was made from a broken network).
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wag.errors import UserError
from wag.geo import LocalFrame, TileGrid
from wag.io import atomic_path
from wag.version import __version__

FORMAT = "wag-tile-database"
FORMAT_VERSION = 1


class TileDatabaseError(UserError):
    """A tile database file that is missing, corrupted, newer than this wag, or made for another
    network."""


@dataclass
class TileDatabase:
    """A tile database in memory (see the module doc for the file).

    Attributes:
        embeddings: ``(n_tiles, D)`` float32 unit rows, flat tile order.
        grid: the tile grid.
        frame: the grid's lat/lon frame, or ``None``.
        meta: the file's ``meta`` object.
        map_png: PNG bytes of the map, or ``None``.
    """

    embeddings: np.ndarray
    grid: TileGrid
    frame: LocalFrame | None
    meta: dict[str, Any]
    map_png: bytes | None = field(default=None, repr=False)

    @property
    def checkpoint_sha256(self) -> str:
        return str(self.meta["checkpoint"]["sha256"])

    @property
    def pano_hw(self) -> tuple[int, int]:
        return tuple(int(v) for v in self.meta["pano_hw"])  # type: ignore[return-value]

    @functools.cached_property
    def map_image(self) -> np.ndarray | None:
        """``(H, W, 3)`` uint8 north-up map of the grid's extent, or ``None``."""
        if self.map_png is None:
            return None
        from PIL import Image

        with Image.open(io.BytesIO(self.map_png)) as im:
            return np.asarray(im.convert("RGB"))


def database_meta(
    grid: TileGrid,
    frame: LocalFrame | None,
    world: dict[str, Any],
    checkpoint: dict[str, Any],
    model_config: dict[str, Any],
    embeddings: np.ndarray,
) -> dict[str, Any]:
    """The ``meta`` object of a database (module doc) for ``(n_tiles, D)`` ``embeddings``."""
    e = np.ascontiguousarray(embeddings, dtype=np.float32)
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "grid": grid.to_dict(),
        "frame": None
        if frame is None
        else {"lat0_deg": frame.lat0_deg, "lon0_deg": frame.lon0_deg},
        "world": dict(world),
        "checkpoint": dict(checkpoint),
        "model_config": dict(model_config),
        "tile_px": int(model_config["aerial_px"]),
        # the ground input: a panorama network's panorama, a pose network's pinhole image
        "pano_hw": [int(v) for v in model_config.get("pano_hw") or model_config["ground_hw"]],
        "dim": int(e.shape[1]),
        "n_tiles": int(e.shape[0]),
        "embeddings_sha256": hashlib.sha256(e.tobytes()).hexdigest(),
        "wag_version": __version__,
    }


def save_tile_database(
    path: str | Path, embeddings: np.ndarray, meta: dict[str, Any], map_png: bytes | None = None
) -> Path:
    """Write a database file atomically; ``meta`` from :func:`database_meta`."""
    e = np.ascontiguousarray(embeddings, dtype=np.float32)
    _check(e, meta, Path(path))
    arrays = {"embeddings": e, "meta": np.array(json.dumps(meta, sort_keys=True))}
    if map_png is not None:
        arrays["map_png"] = np.frombuffer(map_png, dtype=np.uint8)
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)
    return Path(path)


def load_tile_database(path: str | Path) -> TileDatabase:
    """Read and check a database file; any problem is a :class:`TileDatabaseError` naming it."""
    path = Path(path)
    if not path.is_file():
        raise TileDatabaseError(
            f"tile database {path}: no such file; make one with `wag embed WORLD CHECKPOINT "
            f"--out {path}`"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            names = set(z.files)
            if not {"embeddings", "meta"} <= names:
                raise TileDatabaseError(
                    f"tile database {path}: not a {FORMAT} file (it holds {sorted(names)}); "
                    "make one with `wag embed WORLD CHECKPOINT --out FILE.npz`"
                )
            meta = json.loads(str(z["meta"][()]))
            e = np.asarray(z["embeddings"])
            png = z["map_png"].tobytes() if "map_png" in names else None
    except TileDatabaseError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        why = " ".join(str(exc).split())[:200]
        raise TileDatabaseError(
            f"tile database {path} cannot be read ({why}); it is truncated or not an .npz: "
            "make it again with `wag embed WORLD CHECKPOINT --out FILE.npz`"
        ) from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise TileDatabaseError(f"tile database {path}: its meta is not a {FORMAT} header")
    version = meta.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise TileDatabaseError(
            f"tile database {path} has format version {version!r}; this wag reads up to "
            f"{FORMAT_VERSION}: upgrade wag or make the file again with this one"
        )
    _check(e, meta, path)
    if hashlib.sha256(np.ascontiguousarray(e).tobytes()).hexdigest() != meta["embeddings_sha256"]:
        raise TileDatabaseError(
            f"tile database {path}: the embeddings do not match their recorded sha256 "
            "(corrupted); make it again with `wag embed`"
        )
    finite = np.isfinite(e).all(axis=1)
    if not finite.all():
        rows = np.flatnonzero(~finite)
        raise TileDatabaseError(
            f"tile database {path}: {rows.size} of its {len(e)} embeddings hold NaN or infinite "
            f"values (tiles {', '.join(map(str, rows[:3]))}{' ...' if rows.size > 3 else ''}); "
            "make it again with `wag embed`"
        )
    grid = TileGrid.from_dict(meta["grid"])
    f = meta.get("frame")
    frame = None if f is None else LocalFrame(float(f["lat0_deg"]), float(f["lon0_deg"]))
    return TileDatabase(e, grid, frame, meta, png)


def _check(e: np.ndarray, meta: dict[str, Any], path: Path) -> None:
    """The array agrees with ``meta``: shape, dtype, the grid's tile count."""
    try:
        n_tiles = TileGrid.from_dict(meta["grid"]).n_tiles
        want = (int(meta["n_tiles"]), int(meta["dim"]))
        meta["checkpoint"]["sha256"], meta["pano_hw"]  # noqa: B018  (present)
    except (KeyError, TypeError, ValueError) as exc:
        raise TileDatabaseError(f"tile database {path}: incomplete meta ({exc!r})") from None
    if e.dtype != np.float32 or e.shape != want or want[0] != n_tiles:
        raise TileDatabaseError(
            f"tile database {path}: embeddings {e.shape} {e.dtype}, but its meta says {want} "
            f"float32 for a grid of {n_tiles} tiles; make it again with `wag embed`"
        )


def png_bytes(image: np.ndarray) -> bytes:
    """``(H, W, 3)`` uint8 -> PNG bytes (for ``map_png``)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()
