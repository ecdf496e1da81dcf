"""Recorded drives: a folder of panoramas and ``drive.csv``, read (:func:`read_drive`) and written
(:func:`write_drive`).

``drive.csv`` has a header and one row per panorama, in driving order:

* ``image`` (required): the panorama's file name, relative to the folder (PNG, JPEG, anything
  PIL reads; RGB, any size);
* the odometry, one of three forms (only one):

  - ``dx_m,dy_m``: the displacement east and north, metres, from the previous row's position to
    this row's (row 1 on; the first row's cells may be empty: nothing comes before it);
  - ``x_m,y_m``: the odometry's cumulative position, metres east and north of wherever it
    started; the displacement of row ``t`` is ``(x_t - x_(t-1), y_t - y_(t-1))``;
  - ``forward_m,left_m,dyaw_deg`` (a limited-field-of-view camera whose heading is unknown:
    body-frame odometry, :func:`wag.world.routes.body_odometry`): the displacement from the
    previous row's pose in that pose's frame (forward, left, metres) and the change of heading
    (degrees clockwise, in ``[-180, 180]``), row 1 on (the first row's cells may be empty);
* ``heading_deg`` (optional, panoramas only): the azimuth, degrees clockwise from north, that
  column 0 of the row's panorama faces (without it the panoramas must be north-aligned, column 0
  north);
* the truth (optional, for the error): ``lat,lon`` in degrees, and/or ``true_x_m,true_y_m`` in
  metres of the tile database's east/north frame (used when both are given: exact, no
  conversion), and ``true_heading_deg``, the direction the camera faced (degrees clockwise from
  north; a limited-field-of-view drive's heading error).

Every folder file with an image extension must be listed, and every listed file must exist
inside the folder (a name relative to it, without ``..``). No odometry step may be longer than
``max_step_m`` (:data:`MAX_STEP_M`, 1 km; ``wag localize --max-step-m``): a longer one is a unit
or export mistake, which would carry the filter off the map.
Beside it, ``drive.json`` (optional) carries what a drive exported from a synthetic route knows
(``wag world export-drive``): the experiment (one of :data:`wag.system.presets.EXPERIMENTS`)
and seed it reproduces, its initial distribution (``prior``, an experiment ``init``:
``{"kind": "gaussian", "mean_xy": [x, y], "sigma_m": s}``, ``{"kind": "exact", "xy": [x, y]}``
or ``{"kind": "uniform"}``, finite numbers), the world and its route. ``wag localize`` takes the
prior, the settings and the seeding from it unless told otherwise. A drive of a pinhole camera
(``wag world export-drive --camera fov90``; format version 2) names it there: ``"camera":
{"name": "fov90", "kind": "pinhole", "fov_deg": 90.0, "size": [H, W], "mount_yaw_deg": 0.0}``
(:class:`wag.world.camera.Camera`, :attr:`Drive.camera`). Panorama drives stay version 1.

A :class:`Drive` is also what a ROS 2 bag reads as (:func:`wag.localizer.bag.read_bag`): its
images are then lazy ones (:class:`wag.localizer.panorama.LazyImage`, the bag's messages read
when they are stepped), and it has the images' time stamps (:attr:`Drive.stamps_s`) and each
step's odometry noise from the bag's own covariance (:attr:`Drive.odometry_sigma_m`).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from wag.errors import UserError, is_integer
from wag.io import atomic_path, write_json, write_text
from wag.localizer.panorama import probe_image
from wag.localizer.prior import Prior
from wag.system.presets import EXPERIMENTS
from wag.world.camera import Camera

CSV_NAME = "drive.csv"
JSON_NAME = "drive.json"
FORMAT = "wag-drive"
FORMAT_VERSION = 2
#: the version a panorama drive (no camera, no body-frame odometry) is written with
PANORAMA_FORMAT_VERSION = 1
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
COLUMNS = ("image", "dx_m", "dy_m", "x_m", "y_m", "heading_deg", "lat", "lon")
COLUMNS += ("true_x_m", "true_y_m", "forward_m", "left_m", "dyaw_deg", "true_heading_deg")
#: the body-frame odometry's columns (forward, left metres, heading change degrees)
BODY_COLUMNS = ("forward_m", "left_m", "dyaw_deg")
#: The longest odometry step accepted, metres (a car at 130 km/h covers 36 m a second).
MAX_STEP_M = 1000.0
_PAIRS = (("dx_m", "dy_m"), ("x_m", "y_m"), ("lat", "lon"), ("true_x_m", "true_y_m"))


@dataclass
class Drive:
    """A recorded drive (module doc).

    Attributes:
        folder: the drive's folder (or the bag it was read from).
        images: ``T`` images, in driving order: panorama paths, or a bag's lazy images
            (:class:`wag.localizer.panorama.LazyImage`).
        lines: the ``drive.csv`` line of each (for error messages; a bag's: the message's
            place on its topic).
        odometry_xy: ``(T - 1, 2)`` float64 displacements east/north, metres, into rows 1 to
            ``T - 1``; ``None`` for body-frame odometry (``odometry_body``).
        heading_deg: ``(T,)`` float64, or ``None`` (north-aligned panoramas).
        truth_latlon: ``(T, 2)`` float64 degrees, or ``None``.
        truth_xy: ``(T, 2)`` float64 metres, or ``None``.
        meta: ``drive.json`` (``{}`` without it).
        odometry_body: ``(T - 1, 3)`` float64 rows ``(forward_m, left_m, dyaw_deg)`` into rows 1
            to ``T - 1`` (``forward_m,left_m,dyaw_deg``), or ``None``.
        true_heading_deg: ``(T,)`` float64 true camera headings (degrees clockwise from north),
            or ``None``.
        stamps_s: ``(T,)`` float64 time stamps of the images, seconds (a bag's header stamps),
            or ``None`` (a folder drive: :meth:`stamps_or_steps` gives one second a row).
        odometry_sigma_m: ``(T - 1,)`` float64 per-axis position noise of each step's motion,
            metres (a bag's odometry covariance, :mod:`wag.localizer.bag`); NaN where the
            localiser's configured noise applies; ``None``: the configured noise throughout.
        odometry_sigma_scale: ``(T - 1,)`` float64 factors that widen the configured noise of
            steps with NaN ``odometry_sigma_m`` (a gap in a bag's odometry: ``> 1``), or
            ``None`` (1 throughout).
        stamps_ns: ``(T,)`` int64 the stamps in nanoseconds as recorded (a bag's), or ``None``.
        locations: per row, the prefix of an error about it (a bag's ``"BAG: TOPIC message K
            (stamp S s): "``), or ``None`` (``drive.csv``'s file and line).
    """

    folder: Path
    images: list[Any]
    lines: list[int]
    odometry_xy: np.ndarray | None
    heading_deg: np.ndarray | None = None
    truth_latlon: np.ndarray | None = None
    truth_xy: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    odometry_body: np.ndarray | None = None
    true_heading_deg: np.ndarray | None = None
    stamps_s: np.ndarray | None = None
    odometry_sigma_m: np.ndarray | None = None
    odometry_sigma_scale: np.ndarray | None = None
    stamps_ns: np.ndarray | None = None
    locations: list[str] | None = None

    def __len__(self) -> int:
        return len(self.images)

    @property
    def camera(self) -> Any:
        """The :class:`wag.world.camera.Camera` of ``drive.json``'s ``"camera"``, or ``None``
        (a panorama drive, or a camera ``drive.json`` does not name)."""
        return None if "camera" not in self.meta else camera_of(self.meta["camera"])

    @property
    def moves(self) -> np.ndarray:
        """``(T - 1, 2)`` east/north or ``(T - 1, 3)`` body-frame odometry rows, whichever the
        drive has."""
        return self.odometry_xy if self.odometry_body is None else self.odometry_body

    @property
    def step_m(self) -> np.ndarray:
        """``(T - 1,)`` metres the odometry moves into each of rows 1 to ``T - 1``."""
        odo = self.odometry_xy if self.odometry_body is None else self.odometry_body[:, :2]
        return np.hypot(*np.asarray(odo, dtype=np.float64).T)

    @property
    def name(self) -> str:
        """The folder's name (a bag file's without its suffix)."""
        path = self.folder.resolve()
        return path.stem if path.is_file() else path.name

    def where(self, t: int) -> str:
        """``"<folder>/drive.csv:<line>: "`` (or a bag message's location), the prefix of an
        error about row ``t``."""
        if self.locations is not None:
            return self.locations[t]
        return f"{self.folder / CSV_NAME}:{self.lines[t]}: "

    def stamps_or_steps(self) -> np.ndarray:
        """``(T,)`` the images' stamps in seconds, or ``0, 1, 2, ...`` for a drive without."""
        if self.stamps_s is not None:
            return np.asarray(self.stamps_s, dtype=np.float64)
        return np.arange(len(self), dtype=np.float64)

    def truth(self, frame: Any) -> np.ndarray | None:
        """``(T, 2)`` true east/north metres (from ``true_x_m,true_y_m``, else from ``lat,lon``
        through ``frame``, a :class:`wag.geo.LocalFrame`), or ``None``."""
        if self.truth_xy is not None:
            return self.truth_xy
        if self.truth_latlon is None:
            return None
        if frame is None:
            raise UserError(
                f"{self.folder / CSV_NAME}: lat/lon truth needs a tile database with a lat/lon "
                "frame; give true_x_m,true_y_m instead"
            )
        return np.asarray(frame.xy_of_latlon(self.truth_latlon), dtype=np.float64)

    def step_sigma(self, m: int, configured: Callable[[np.ndarray], float] | None) -> float | None:
        """The position noise (metres) of odometry row ``m`` (into row ``m + 1``): the drive's
        own (:attr:`odometry_sigma_m`), else the configured one ``configured(row)`` widened by
        :attr:`odometry_sigma_scale`; ``None`` where that is the configured noise unchanged (or
        ``configured`` is ``None``)."""
        if self.odometry_sigma_m is not None and math.isfinite(self.odometry_sigma_m[m]):
            return float(self.odometry_sigma_m[m])
        scale = 1.0 if self.odometry_sigma_scale is None else float(self.odometry_sigma_scale[m])
        if scale == 1.0 or configured is None:
            return None
        return scale * float(configured(self.moves[m]))

    def truncated(self, n: int | None) -> Drive:
        """The first ``n`` rows (all when ``None``)."""
        if n is None or n >= len(self):
            return self
        return self.select(range(n))

    def select(
        self, rows: Sequence[int], configured: Callable[[np.ndarray], float] | None = None
    ) -> Drive:
        """The drive of rows ``rows`` (increasing) only, as if the others had not been recorded:
        the odometry of the rows left out composed into the next kept row's (east/north moves
        summed, body-frame moves composed in SE(2): :func:`compose_body`), and their noise
        added in quadrature (each row's :meth:`step_sigma`, ``configured`` giving the configured
        one; the configured noise of the composed move where every row has it unchanged)."""
        rows = [int(r) for r in rows]
        if any(b <= a for a, b in zip(rows, rows[1:], strict=False)) or not rows:
            raise ValueError(f"rows must be increasing and not empty; got {rows[:5]}...")
        if rows[0] < 0 or rows[-1] >= len(self):
            raise ValueError(f"rows must be in [0, {len(self)}); got {rows[0]}..{rows[-1]}")
        spans = [range(a, b) for a, b in zip(rows, rows[1:], strict=False)]  # odometry rows
        moves = np.asarray(self.moves, dtype=np.float64)
        body = self.odometry_body is not None
        composed = np.empty((len(spans), moves.shape[1]))
        sigma, scale = np.full(len(spans), np.nan), np.ones(len(spans))
        own = self.odometry_sigma_m
        widen = self.odometry_sigma_scale
        for k, span in enumerate(spans):
            if len(span) == 1:  # a row kept as it is, bit for bit
                m = span[0]
                composed[k] = moves[m]
                sigma[k] = np.nan if own is None else own[m]
                scale[k] = 1.0 if widen is None else widen[m]
                continue
            composed[k] = compose_body(moves[span]) if body else moves[span].sum(axis=0)
            parts = [self.step_sigma(m, configured) for m in span]
            if all(p is not None for p in parts):
                sigma[k] = math.sqrt(sum(p * p for p in parts))  # type: ignore[operator]
            elif configured is not None and any(p is not None for p in parts):
                each = [
                    float(configured(moves[m])) if p is None else p
                    for m, p in zip(span, parts, strict=True)
                ]
                sigma[k] = math.sqrt(sum(v * v for v in each))
            elif configured is None and widen is not None:
                scale[k] = float(np.max(widen[span]))  # without the model: the widest factor

        def cut(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else np.asarray(a)[rows]

        return replace(
            self,
            images=[self.images[r] for r in rows],
            lines=[self.lines[r] for r in rows],
            odometry_xy=None if body else composed,
            odometry_body=composed if body else None,
            heading_deg=cut(self.heading_deg),
            truth_latlon=cut(self.truth_latlon),
            truth_xy=cut(self.truth_xy),
            true_heading_deg=cut(self.true_heading_deg),
            stamps_s=cut(self.stamps_s),
            stamps_ns=cut(self.stamps_ns),
            odometry_sigma_m=None if own is None and np.isnan(sigma).all() else sigma,
            odometry_sigma_scale=None if np.all(scale == 1.0) else scale,
            locations=None if self.locations is None else [self.locations[r] for r in rows],
        )


def compose_body(rows: np.ndarray) -> np.ndarray:
    """``(3,)`` the one body-frame move ``(forward_m, left_m, dyaw_deg)`` of ``(K, 3)`` moves made
    one after the other (each in the frame the previous ones left; headings clockwise): the
    SE(2) product, the heading change wrapped to ``[-180, 180]``."""
    a = b = psi = 0.0  # forward, left metres and yaw (radians, counter-clockwise) so far
    for f, left, dyaw in np.asarray(rows, dtype=np.float64).reshape(-1, 3):
        c, s = math.cos(psi), math.sin(psi)
        a, b = a + f * c - left * s, b + f * s + left * c
        psi -= math.radians(dyaw)
    turn = -math.degrees(math.atan2(math.sin(psi), math.cos(psi)))
    return np.array([a, b, turn])


def long_step(odometry_xy: np.ndarray, max_step_m: float) -> int | None:
    """The index of the first ``(K, 2)`` odometry row longer than ``max_step_m`` metres (or not
    finite), or ``None``."""
    length = np.hypot(*np.asarray(odometry_xy, dtype=np.float64).reshape(-1, 2).T)
    bad = np.flatnonzero(~(length <= max_step_m))
    return int(bad[0]) if bad.size else None


def read_drive(folder: str | Path, max_step_m: float = MAX_STEP_M) -> Drive:
    """Read and check a drive folder; a problem is a :class:`UserError` naming the file and the
    line (missing or unlisted images, an image outside the folder, non-numeric cells, a step
    longer than ``max_step_m`` metres, missing columns, an empty folder, a bad ``drive.json``)."""
    folder = Path(folder)
    csv_path = _csv_of(folder)
    rows, lines, columns = _read_rows(csv_path)
    images = _image_paths(rows, lines, csv_path, folder)
    _check_listed(images, lines, csv_path, folder)
    cells = _Cells(rows, lines, csv_path)
    body = _body_odometry(cells, max_step_m) if "forward_m" in columns else None
    odo = _odometry(cells, columns, max_step_m) if body is None else None
    heading = cells.numbers("heading_deg") if "heading_deg" in columns else None
    latlon = _latlon(cells) if "lat" in columns else None
    true_xy = (
        np.stack([cells.numbers("true_x_m"), cells.numbers("true_y_m")], axis=1)
        if "true_x_m" in columns
        else None
    )
    true_heading = cells.numbers("true_heading_deg") if "true_heading_deg" in columns else None
    meta = _read_meta(folder)
    return Drive(folder, images, lines, odo, heading, latlon, true_xy, meta, body, true_heading)


def _csv_of(folder: Path) -> Path:
    """The folder's ``drive.csv``, or a :class:`UserError` for a missing or empty folder or one
    without it."""
    if not folder.is_dir():
        raise UserError(f"drive {folder}: no such folder")
    csv_path = folder / CSV_NAME
    if not csv_path.is_file():
        if not any(folder.iterdir()):
            raise UserError(
                f"drive {folder} is empty: put the panoramas and a {CSV_NAME} listing them "
                "(columns image,dx_m,dy_m[,heading_deg][,lat,lon]) there"
            )
        raise UserError(
            f"drive {folder}: no {CSV_NAME}; list the panoramas in it (columns "
            "image,dx_m,dy_m[,heading_deg][,lat,lon] or image,x_m,y_m,...)"
        )
    return csv_path


def _image_paths(
    rows: list[dict[str, str]], lines: list[int], csv_path: Path, folder: Path
) -> list[Path]:
    """Each row's image: a file of the folder (a name relative to it, without ``..``) that PIL
    can open."""
    images = []
    for row, line in zip(rows, lines, strict=True):
        name = row["image"].strip()
        if not name:
            raise UserError(f"{csv_path}:{line}: the image cell is empty")
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise UserError(
                f"{csv_path}:{line}: image {name}: must be a file of the drive's folder {folder} "
                "(a name relative to it, without ..); copy the panorama into the folder"
            )
        path = folder / name
        if not path.is_file():
            raise UserError(f"{csv_path}:{line}: image {name}: no such file in {folder}")
        probe_image(path, f"{csv_path}:{line}: ")
        images.append(path)
    return images


def _check_listed(images: list[Path], lines: list[int], csv_path: Path, folder: Path) -> None:
    """A :class:`UserError` unless every image of the folder is listed, and listed once."""
    seen: dict[Path, int] = {}
    for path, line in zip(images, lines, strict=True):
        if path in seen:
            raise UserError(
                f"{csv_path}:{line}: image {path.name} is listed twice (also on line "
                f"{seen[path]}); list every panorama once"
            )
        seen[path] = line
    unlisted = sorted(
        p.name
        for p in folder.iterdir()
        if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file() and p not in seen
    )
    if unlisted:
        n = len(images)
        raise UserError(
            f"{csv_path} has {n} rows but {folder} holds {n + len(unlisted)} "
            f"images: {', '.join(unlisted[:3])}{' ...' if len(unlisted) > 3 else ''} not "
            "listed; list every panorama once, or move the others out"
        )


@dataclass(frozen=True)
class _Cells:
    """The rows of a ``drive.csv`` (and their line numbers), read as numbers column by column."""

    rows: list[dict[str, str]]
    lines: list[int]
    csv_path: Path

    def numbers(self, name: str, first_may_be_empty: bool = False) -> np.ndarray:
        """Column ``name`` as float64, or a :class:`UserError` naming the first cell that is not
        a finite number (with ``first_may_be_empty``, an empty first cell reads 0)."""
        out = np.empty(len(self.rows), dtype=np.float64)
        for k, (row, line) in enumerate(zip(self.rows, self.lines, strict=True)):
            cell = row[name].strip()
            if first_may_be_empty and k == 0 and cell == "":
                out[k] = 0.0
                continue
            try:
                out[k] = float(cell)
            except ValueError:
                out[k] = math.nan
            if not math.isfinite(out[k]):
                raise UserError(
                    f"{self.csv_path}:{line}: {name}={cell!r} is not a number; give a finite "
                    f"number{' (metres)' if name.endswith('_m') else ''}"
                )
        return out


def _odometry(cells: _Cells, columns: list[str], max_step_m: float) -> np.ndarray:
    """The ``(T - 1, 2)`` displacements from ``dx_m,dy_m`` or the differences of ``x_m,y_m``;
    a :class:`UserError` for a step longer than ``max_step_m``."""
    if "dx_m" in columns:
        odo = np.stack([cells.numbers("dx_m", True), cells.numbers("dy_m", True)], axis=1)[1:]
    else:
        pos = np.stack([cells.numbers("x_m"), cells.numbers("y_m")], axis=1)
        with np.errstate(over="ignore"):  # an infinite step is refused below
            odo = np.diff(pos, axis=0)
    k = long_step(odo, max_step_m)
    if k is not None:
        form = "dx_m,dy_m" if "dx_m" in columns else "x_m,y_m from the previous row"
        raise UserError(
            f"{cells.csv_path}:{cells.lines[k + 1]}: the odometry ({form}) moves "
            f"{np.hypot(*odo[k]):.3g} m in one step, more than --max-step-m {max_step_m:g}; "
            "give metres, or raise --max-step-m"
        )
    return odo


def _body_odometry(cells: _Cells, max_step_m: float) -> np.ndarray:
    """The ``(T - 1, 3)`` body-frame rows ``forward_m,left_m,dyaw_deg``; a :class:`UserError`
    for a step longer than ``max_step_m`` or a turn outside ``[-180, 180]`` degrees."""
    odo = np.stack([cells.numbers(c, True) for c in BODY_COLUMNS], axis=1)[1:]
    k = long_step(odo[:, :2], max_step_m)
    if k is not None:
        raise UserError(
            f"{cells.csv_path}:{cells.lines[k + 1]}: the odometry (forward_m,left_m) moves "
            f"{np.hypot(*odo[k, :2]):.3g} m in one step, more than --max-step-m {max_step_m:g}; "
            "give metres, or raise --max-step-m"
        )
    bad = np.flatnonzero(np.abs(odo[:, 2]) > 180.0)
    if bad.size:
        k = int(bad[0])
        raise UserError(
            f"{cells.csv_path}:{cells.lines[k + 1]}: dyaw_deg={odo[k, 2]:g} is not a turn in "
            "[-180, 180] degrees; give the heading change in degrees, wrapped"
        )
    return odo


def _latlon(cells: _Cells) -> np.ndarray:
    """The ``(T, 2)`` ``lat,lon`` truth, or a :class:`UserError` for a position not on Earth."""
    latlon = np.stack([cells.numbers("lat"), cells.numbers("lon")], axis=1)
    bad = np.flatnonzero((np.abs(latlon[:, 0]) > 90) | (np.abs(latlon[:, 1]) > 180))
    if bad.size:
        k = int(bad[0])
        raise UserError(
            f"{cells.csv_path}:{cells.lines[k]}: lat={latlon[k, 0]:g}, lon={latlon[k, 1]:g} is "
            "not a position on Earth (lat in [-90, 90], lon in [-180, 180] degrees)"
        )
    return latlon


def _read_rows(csv_path: Path) -> tuple[list[dict[str, str]], list[int], list[str]]:
    try:
        with open(csv_path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            columns = [c.strip() for c in reader.fieldnames or []]
            rows, lines = [], []
            for row in reader:
                if not any((v or "").strip() for v in row.values() if isinstance(v, str)):
                    continue  # a blank line
                if None in row or any(v is None for v in row.values()):
                    raise UserError(
                        f"{csv_path}:{reader.line_num}: {len([v for v in row.values() if v])} "
                        f"cells for {len(columns)} columns; give one cell per column"
                    )
                rows.append({k.strip(): v for k, v in row.items()})
                lines.append(reader.line_num)
    except UnicodeDecodeError:
        raise UserError(f"{csv_path}: not UTF-8 text; save it as a plain CSV file") from None
    except csv.Error as exc:
        raise UserError(f"{csv_path}: not a CSV file ({exc})") from None
    unknown = [c for c in columns if c not in COLUMNS]
    if unknown:
        raise UserError(
            f"{csv_path}:1: unknown column {unknown[0]!r}; the columns are {', '.join(COLUMNS)}"
        )
    if "image" not in columns:
        raise UserError(f"{csv_path}:1: no image column; the header must name image first")
    for a, b in _PAIRS:
        if (a in columns) != (b in columns):
            one, other = (a, b) if a in columns else (b, a)
            raise UserError(f"{csv_path}:1: column {one} without {other}; give both")
    _check_body_columns(columns, csv_path)
    odometry = [p for p in _PAIRS[:2] if p[0] in columns] + [BODY_COLUMNS] * (
        "forward_m" in columns
    )
    if len(odometry) != 1:
        raise UserError(
            f"{csv_path}:1: give the odometry as dx_m,dy_m (per-row displacements), as "
            "x_m,y_m (cumulative positions) or as forward_m,left_m,dyaw_deg (body frame), one "
            f"of the three; the header has {columns}"
        )
    if not rows:
        raise UserError(f"{csv_path}: no rows; list one panorama per row under the header")
    if len(rows) < 2:
        raise UserError(f"{csv_path}: one row; a drive needs at least two panoramas")
    return rows, lines, columns


def _check_body_columns(columns: list[str], csv_path: Path) -> None:
    """A :class:`UserError` for a partial ``forward_m,left_m,dyaw_deg`` or for ``heading_deg``
    (a panorama's column 0) beside it."""
    have = [c for c in BODY_COLUMNS if c in columns]
    if have and len(have) != len(BODY_COLUMNS):
        missing = [c for c in BODY_COLUMNS if c not in columns]
        raise UserError(
            f"{csv_path}:1: column {have[0]} without {', '.join(missing)}; the body-frame "
            "odometry is forward_m,left_m,dyaw_deg, all three"
        )
    if have and "heading_deg" in columns:
        raise UserError(
            f"{csv_path}:1: heading_deg (the azimuth of a panorama's column 0) with body-frame "
            "odometry; a camera drive's true headings go in true_heading_deg"
        )


def _read_meta(folder: Path) -> dict[str, Any]:
    path = folder / JSON_NAME
    if not path.is_file():
        return {}
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: not valid JSON ({exc}); fix it or delete it") from None
    return check_meta(meta, path)


def check_meta(meta: Any, path: Any) -> dict[str, Any]:
    """``meta``, a drive's description (``drive.json``, or a bag's ``/wag/drive`` message),
    checked; a :class:`UserError` naming ``path`` for a bad one."""
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise UserError(f"{path}: not a {FORMAT} description; fix it or delete it")
    version = meta.get("format_version", 0)
    if not is_integer(version):
        raise UserError(f"{path}: format_version {version!r} is not a whole number")
    if version > FORMAT_VERSION:
        raise UserError(f"{path}: format version {meta['format_version']} is newer than this wag")
    experiment = meta.get("experiment")
    if experiment is not None and experiment not in EXPERIMENTS:
        raise UserError(
            f"{path}: experiment {experiment!r} is not one of wag's experiments "
            f"({', '.join(EXPERIMENTS)}); fix it or delete it"
        )
    if "seed" in meta and not (is_integer(meta["seed"]) and meta["seed"] >= 0):
        raise UserError(f"{path}: seed {meta['seed']!r} must be a whole number >= 0")
    if "camera" in meta:
        try:
            camera_of(meta["camera"])
        except (ValueError, KeyError, TypeError) as exc:
            why = str(exc) if not isinstance(exc, KeyError) else f"no {exc}"
            raise UserError(
                f"{path}: camera {meta['camera']!r}: {why}; fix it or delete it"
            ) from None
    if "prior" in meta:
        try:
            Prior.from_init(meta["prior"])
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            why = str(exc) if not isinstance(exc, KeyError) else f"no {exc}"
            raise UserError(
                f"{path}: prior {meta['prior']!r}: {why}; fix it (finite metres) or delete it"
            ) from None
    return meta


def camera_meta(camera: Camera) -> dict[str, Any]:
    """``drive.json``'s ``"camera"`` of a :class:`wag.world.camera.Camera` (module doc)."""
    return {
        "name": camera.name,
        "kind": camera.kind,
        "fov_deg": float(camera.fov_deg),
        "size": [int(v) for v in camera.size],
        "mount_yaw_deg": float(camera.mount_yaw_deg),
    }


def camera_of(doc: dict[str, Any]) -> Camera:
    """The :class:`wag.world.camera.Camera` that ``drive.json``'s ``"camera"`` describes (a
    ValueError, KeyError or TypeError for a bad one)."""
    if not isinstance(doc, dict):
        raise TypeError(f"a camera is an object with kind, fov_deg, size; got {doc!r}")
    return Camera(
        str(doc["kind"]),
        float(doc["fov_deg"]),
        tuple(doc["size"]),
        float(doc.get("mount_yaw_deg", 0.0)),
    )


def write_drive(
    folder: str | Path,
    panoramas: Any,
    odometry_xy: np.ndarray | None,
    truth_latlon: np.ndarray | None = None,
    truth_xy: np.ndarray | None = None,
    heading_deg: np.ndarray | None = None,
    meta: dict[str, Any] | None = None,
    odometry_body: np.ndarray | None = None,
    true_heading_deg: np.ndarray | None = None,
    camera: Camera | None = None,
) -> Path:
    """Write a drive: ``panoramas`` a sequence of ``T`` ``(H, W, 3)`` uint8 images (saved as
    ``000000.png``...), the odometry (``odometry_xy`` ``(T - 1, 2)`` metres east/north, or
    ``odometry_body`` ``(T - 1, 3)`` forward, left metres and heading change degrees, with
    ``odometry_xy=None``), the optional truth and headings, and ``meta`` as ``drive.json`` (with
    ``camera``'s description: a camera drive is format version 2, a panorama drive 1). Each file
    is written atomically, ``drive.csv`` last, so a folder without it is an interrupted export.
    Refuses a folder that already holds a drive."""
    from PIL import Image

    folder = Path(folder)
    if (folder / CSV_NAME).exists():
        raise UserError(f"{folder} already holds a drive ({CSV_NAME}); choose another folder")
    if (odometry_xy is None) == (odometry_body is None):
        raise ValueError("give one odometry: odometry_xy (T - 1, 2) or odometry_body (T - 1, 3)")
    odo = np.asarray(odometry_xy if odometry_body is None else odometry_body, dtype=np.float64)
    n = len(odo) + 1
    names = []
    for t, image in enumerate(panoramas):
        name = f"{t:06d}.png"
        with atomic_path(folder / name, suffix=".png") as tmp:
            Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).save(tmp, format="PNG")
        names.append(name)
    if len(names) != n:
        raise ValueError(f"{len(names)} panoramas for {len(odo)} odometry rows; need one more")
    extras = {"heading_deg": heading_deg, "lat": truth_latlon, "true_x_m": truth_xy}
    extras["true_heading_deg"] = true_heading_deg
    lines = _csv_lines(names, odo, extras)
    if meta is not None or camera is not None:
        plain = camera is None and odometry_body is None
        head = {"format": FORMAT, "format_version": PANORAMA_FORMAT_VERSION if plain else 2}
        cam = {} if camera is None else {"camera": camera_meta(camera)}
        write_json(folder / JSON_NAME, {**head, **(meta or {}), **cam})
    write_text(folder / CSV_NAME, "\n".join(lines) + "\n")
    return folder


#: each optional column group of ``drive.csv``, by its first column (in the header's order)
_GROUPS = {
    "heading_deg": ("heading_deg",),
    "lat": ("lat", "lon"),
    "true_x_m": ("true_x_m", "true_y_m"),
    "true_heading_deg": ("true_heading_deg",),
}


def _csv_lines(names: list[str], odo: np.ndarray, extras: dict[str, Any]) -> list[str]:
    """``drive.csv``'s lines: the header, then each image with its odometry (empty on row 0:
    ``dx_m,dy_m`` or ``forward_m,left_m,dyaw_deg``) and the ``extras`` given (not ``None``)."""
    odo_cols = ["dx_m", "dy_m"] if odo.shape[1] == 2 else list(BODY_COLUMNS)
    header = ["image", *odo_cols]
    for key, cols in _GROUPS.items():
        header += list(cols) * (extras[key] is not None)
    lines = [",".join(header)]
    for t, name in enumerate(names):
        cells = [name] + ([""] * len(odo_cols) if t == 0 else [repr(float(v)) for v in odo[t - 1]])
        for key in _GROUPS:
            if extras[key] is not None:
                cells += [repr(float(v)) for v in np.atleast_1d(extras[key][t])]
        lines.append(",".join(cells))
    return lines
