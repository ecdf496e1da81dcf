"""VIGOR (Zhu et al., CVPR 2021) in its released layout, as a :class:`~wag.data.pairs.PairDataset`.

Layout read (``root`` is the folder that holds the four cities)::

    root/<City>/panorama/<id>,<lat>,<lng>,.jpg
    root/<City>/satellite/satellite_<lat>_<lng>.png        640 x 640, north up
    root/splits/<City>/satellite_list.txt                  one satellite file per line
    root/splits/<City>/same_area_balanced_train.txt        13 fields per line (below)
    root/splits/<City>/same_area_balanced_test.txt
    root/splits/<City>/pano_label_balanced.txt             every panorama of the city

A split line is the panorama file, then four ``(satellite file, row offset, column offset)``
triples, offsets in pixels of the 640 x 640 aerial image; the first satellite is the positive,
the other three the semi-positives. The panorama stands at pixel row ``320 + row_offset`` and
column ``320 - column_offset`` of each aerial image. Image rows grow southwards and columns
eastwards, so the location relative to the aerial image's centre is, in metres::

    east  = -column_offset * m_per_px        north = -row_offset * m_per_px

(:func:`offset_to_dxy`). Protocols: *same-area* trains on ``same_area_balanced_train.txt`` and
tests on ``same_area_balanced_test.txt`` of all four cities; *cross-area* trains on every
panorama (``pano_label_balanced.txt``) of NewYork and Seattle and tests on every panorama of
SanFrancisco and Chicago.

Panoramas: VIGOR's are north-aligned with north at their centre column (the way Google's
panoramas face their heading at the centre column); the loader rolls each by
``north_col_frac * W`` columns so that column 0 faces north, the :class:`PairSample`
convention (azimuth clockwise, east at ``W / 4``). Pass ``north_col_frac=0`` for panoramas
that already face north at column 0.

``xy`` of a sample is in the local frame (:class:`wag.geo.LocalFrame`) of its city, centred on
the mean latitude/longitude of the city's satellite images, shifted east by
``CITY_SEPARATION_M * k`` for the ``k``-th city of :data:`CITIES` so that samples of different
cities never look close to a batch sampler.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from wag.data.pairs import PairSample
from wag.geo import LocalFrame

CITIES = ("NewYork", "Seattle", "SanFrancisco", "Chicago")
#: Fraction of the panorama width at which VIGOR's panoramas face north (rolled to column 0).
NORTH_COL_FRAC = 0.5
#: Ground resolution of the released aerial images, metres per pixel.
METERS_PER_PIXEL = {
    "NewYork": 0.113248,
    "Seattle": 0.100817,
    "SanFrancisco": 0.118141,
    "Chicago": 0.111262,
}
SAT_PX = 640
CITY_SEPARATION_M = 1.0e6
SPLIT_FILES = {
    "same": {"train": "same_area_balanced_train.txt", "test": "same_area_balanced_test.txt"},
    "cross": {"train": "pano_label_balanced.txt", "test": "pano_label_balanced.txt"},
}
PROTOCOL_CITIES = {
    "same": {"train": CITIES, "test": CITIES},
    "cross": {"train": ("NewYork", "Seattle"), "test": ("SanFrancisco", "Chicago")},
}
FIELDS_PER_LINE = 13
GET_VIGOR = (
    "request VIGOR from its authors (github.com/Jeff-Zilence/VIGOR) and unpack it so that "
    "ROOT/<City>/ and ROOT/splits/ exist"
)


class VigorError(ValueError):
    """A VIGOR file is missing or malformed: the message names the file (and line) and the fix."""


@dataclass(frozen=True)
class VigorRecord:
    """One parsed split line.

    Attributes:
        city: one of :data:`CITIES`.
        pano: panorama file name (inside ``<City>/panorama``).
        pano_latlon: ``(2,)`` float64 degrees, from the file name.
        sats: the four satellite file names, positive first.
        offsets_rc: ``(4, 2)`` float64 pixels, ``(row offset, column offset)`` per satellite.
        source: ``"<split file>:<line number>"`` for error messages.
    """

    city: str
    pano: str
    pano_latlon: np.ndarray
    sats: tuple[str, str, str, str]
    offsets_rc: np.ndarray
    source: str


def parse_pano_name(name: str, where: str = "") -> tuple[str, float, float]:
    """``"<id>,<lat>,<lng>,.jpg"`` -> ``(id, lat, lng)``."""
    parts = name.split(",")
    try:
        if len(parts) != 4 or parts[3] != ".jpg":
            raise ValueError
        return parts[0], float(parts[1]), float(parts[2])
    except ValueError:
        raise VigorError(
            f"{where}panorama file name {name!r} is not '<id>,<lat>,<lng>,.jpg'"
        ) from None


def parse_sat_name(name: str, where: str = "") -> tuple[float, float]:
    """``"satellite_<lat>_<lng>.png"`` -> ``(lat, lng)``."""
    try:
        if not (name.startswith("satellite_") and name.endswith(".png")):
            raise ValueError
        lat, lng = name[len("satellite_") : -len(".png")].split("_")
        return float(lat), float(lng)
    except ValueError:
        raise VigorError(
            f"{where}satellite file name {name!r} is not 'satellite_<lat>_<lng>.png'"
        ) from None


def offset_to_dxy(offsets_rc: np.ndarray, m_per_px: float) -> np.ndarray:
    """Split-file pixel offsets ``(..., 2)`` (row, column) -> ``(..., 2)`` float64 metres
    (east, north) of the panorama relative to the aerial image's centre (see the module
    docstring)."""
    rc = np.asarray(offsets_rc, dtype=np.float64)
    return np.stack([-rc[..., 1] * m_per_px, -rc[..., 0] * m_per_px], axis=-1)


def parse_split_line(line: str, city: str, source: str) -> VigorRecord:
    """Parse one 13-field split line; ``source`` (``file:line``) goes into error messages."""
    fields = line.split()
    if len(fields) != FIELDS_PER_LINE:
        raise VigorError(
            f"{source}: expected {FIELDS_PER_LINE} space-separated fields (panorama, then 4 x "
            f"(satellite, row offset, column offset)); got {len(fields)}. "
            "Re-extract the split file from VIGOR."
        )
    where = f"{source}: "
    _, lat, lng = parse_pano_name(fields[0], where)
    sats = tuple(fields[1::3])
    for s in sats:
        parse_sat_name(s, where)
    try:
        offsets = np.array([[float(fields[2 + 3 * k]), float(fields[3 + 3 * k])] for k in range(4)])
    except ValueError:
        raise VigorError(
            f"{where}offsets {fields[2::3]} / {fields[3::3]} are not numbers"
        ) from None
    return VigorRecord(city, fields[0], np.array([lat, lng]), sats, offsets, source)  # type: ignore[arg-type]


def read_split(path: Path, city: str) -> list[VigorRecord]:
    """Every record of a split file (blank lines skipped)."""
    if not path.is_file():
        raise VigorError(f"split file {path} does not exist; {GET_VIGOR}")
    out = []
    with open(path, encoding="utf-8") as fh:
        for n, line in enumerate(fh, start=1):
            if line.strip():
                out.append(parse_split_line(line, city, f"{path}:{n}"))
    return out


def read_satellite_list(path: Path) -> list[str]:
    """Satellite file names of ``satellite_list.txt`` (each validated)."""
    if not path.is_file():
        raise VigorError(f"satellite list {path} does not exist; {GET_VIGOR}")
    names = []
    with open(path, encoding="utf-8") as fh:
        for n, line in enumerate(fh, start=1):
            name = line.strip()
            if name:
                parse_sat_name(name, f"{path}:{n}: ")
                names.append(name)
    if not names:
        raise VigorError(f"satellite list {path} is empty; {GET_VIGOR}")
    return names


def read_image(path: Path, size_hw: tuple[int, int] | None, source: str) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB, resized (bilinear) to ``size_hw`` if given."""
    try:
        with Image.open(path) as im:
            im = im.convert("RGB")
            if size_hw is not None and (im.height, im.width) != tuple(size_hw):
                im = im.resize((int(size_hw[1]), int(size_hw[0])), Image.Resampling.BILINEAR)
            return np.asarray(im, dtype=np.uint8).copy()
    except FileNotFoundError:
        raise VigorError(f"{source}: image {path} does not exist; {GET_VIGOR}") from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise VigorError(
            f"{source}: image {path} cannot be read ({exc}); re-extract it from VIGOR"
        ) from None


def north_at_column_0(pano: np.ndarray, north_col_frac: float) -> np.ndarray:
    """Roll a ``(H, W, 3)`` panorama whose north is at column ``north_col_frac * W`` to column 0."""
    shift = int(round(north_col_frac * pano.shape[1])) % pano.shape[1]
    return np.roll(pano, -shift, axis=1) if shift else pano


class VigorCity:
    """Satellite list and local frame of one city."""

    def __init__(self, root: Path, city: str):
        if city not in CITIES:
            raise VigorError(f"unknown VIGOR city {city!r}; valid cities: {list(CITIES)}")
        self.root, self.name = Path(root), city
        self.m_per_px = METERS_PER_PIXEL[city]
        self.split_dir = self.root / "splits" / city
        self.satellites = read_satellite_list(self.split_dir / "satellite_list.txt")
        latlon = np.array([parse_sat_name(s) for s in self.satellites])
        self.frame = LocalFrame(float(latlon[:, 0].mean()), float(latlon[:, 1].mean()))
        self.shift_x = CITY_SEPARATION_M * CITIES.index(city)
        self.satellite_xy = self.xy_of_latlon(latlon)

    def xy_of_latlon(self, latlon: np.ndarray) -> np.ndarray:
        """``(..., 2)`` degrees -> ``(..., 2)`` float64 metres in this city's (shifted) frame."""
        xy = self.frame.xy_of_latlon(latlon)
        xy[..., 0] += self.shift_x
        return xy


class VigorDataset:
    """VIGOR as a :class:`~wag.data.pairs.PairDataset` of :class:`~wag.data.pairs.PairSample`.

    Args:
        root: the VIGOR folder (holding ``<City>/`` and ``splits/``).
        split: ``"train"`` or ``"test"``.
        protocol: ``"same"`` (same-area) or ``"cross"`` (cross-area).
        cities: restrict to these cities (must belong to the protocol's split).
        ground_size: ``(H, W)`` of the returned panoramas; ``None`` keeps the file's size.
        aerial_size: ``S`` of the returned aerial images; ``None`` keeps the file's size.
        semi_index: which semi-positive (0, 1, 2) a sample carries; ``None`` draws one per
            sample from ``np.random.default_rng([seed, epoch, k])`` (see :meth:`set_epoch`).
        seed: seed of that draw.
        north_col_frac: where north is in the files' panoramas (fraction of the width); the
            returned panoramas face north at column 0.
    """

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        protocol: str = "same",
        cities: tuple[str, ...] | list[str] | None = None,
        ground_size: tuple[int, int] | None = None,
        aerial_size: int | None = None,
        semi_index: int | None = None,
        seed: int = 0,
        north_col_frac: float = NORTH_COL_FRAC,
    ):
        if protocol not in SPLIT_FILES:
            raise VigorError(
                f"unknown VIGOR protocol {protocol!r}; valid protocols: {list(SPLIT_FILES)}"
            )
        if split not in SPLIT_FILES[protocol]:
            raise VigorError(
                f"unknown VIGOR split {split!r}; valid splits: {list(SPLIT_FILES[protocol])}"
            )
        if semi_index is not None and semi_index not in (0, 1, 2):
            raise VigorError(f"semi_index must be 0, 1, 2 or None; got {semi_index!r}")
        allowed = PROTOCOL_CITIES[protocol][split]
        cities = tuple(cities) if cities is not None else allowed
        bad = [c for c in cities if c not in allowed]
        if bad:
            raise VigorError(
                f"cities {bad} are not in the {protocol}-area {split} split; valid: {list(allowed)}"
            )
        self.root = Path(root)
        if not self.root.is_dir():
            raise VigorError(f"VIGOR root {self.root} does not exist; {GET_VIGOR}")
        self.split, self.protocol, self.cities = split, protocol, cities
        self.ground_size = tuple(ground_size) if ground_size is not None else None
        self.aerial_size = aerial_size
        self.semi_index, self.seed, self.epoch = semi_index, int(seed), 0
        self.north_col_frac = float(north_col_frac)
        self.city = {c: VigorCity(self.root, c) for c in cities}
        self.records: list[VigorRecord] = []
        for c in cities:
            self.records += read_split(self.city[c].split_dir / SPLIT_FILES[protocol][split], c)
        if not self.records:
            raise VigorError(
                f"the {protocol}-area {split} split of {list(cities)} under {self.root} "
                "has no lines"
            )
        self.locations_xy = np.array(
            [self.city[r.city].xy_of_latlon(r.pano_latlon) for r in self.records]
        )
        fps = {SAT_PX * METERS_PER_PIXEL[c] for c in cities}
        #: the largest aerial footprint among the selected cities (metres).
        self.footprint_m = float(max(fps))

    def __len__(self) -> int:
        return len(self.records)

    def set_epoch(self, epoch: int) -> None:
        """Change the seeded semi-positive draw (when ``semi_index`` is None) for a new epoch."""
        self.epoch = int(epoch)

    def _semi_choice(self, k: int) -> int:
        if self.semi_index is not None:
            return self.semi_index
        return int(np.random.default_rng([self.seed, self.epoch, k]).integers(3))

    def _aerial(self, rec: VigorRecord, m: int) -> np.ndarray:
        size = (self.aerial_size, self.aerial_size) if self.aerial_size is not None else None
        return read_image(self.root / rec.city / "satellite" / rec.sats[m], size, rec.source)

    def ground(self, k: int) -> np.ndarray:
        """``(Hg, Wg, 3)`` uint8 panorama of sample ``k``, column 0 facing north."""
        rec = self.records[k]
        img = read_image(self.root / rec.city / "panorama" / rec.pano, self.ground_size, rec.source)
        return north_at_column_0(img, self.north_col_frac)

    def satellite_offsets_xy(self, k: int) -> np.ndarray:
        """``(4, 2)`` float64 metres: location minus each satellite's centre (positive first)."""
        rec = self.records[k]
        return offset_to_dxy(rec.offsets_rc, METERS_PER_PIXEL[rec.city])

    def satellite_centers_xy(self, k: int) -> np.ndarray:
        """``(4, 2)`` float64 metres: centres of the four satellites of sample ``k`` (file
        names)."""
        rec = self.records[k]
        return self.city[rec.city].xy_of_latlon(np.array([parse_sat_name(s) for s in rec.sats]))

    def semi_positives(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """All three semi-positives: ``(3, S, S, 3)`` uint8 images and ``(3, 2)`` offsets
        (metres)."""
        rec = self.records[k]
        return np.stack([self._aerial(rec, m) for m in (1, 2, 3)]), self.satellite_offsets_xy(k)[1:]

    def __getitem__(self, k: int) -> PairSample:
        if not -len(self) <= k < len(self):
            raise IndexError(f"sample {k} out of range for {len(self)} VIGOR samples")
        k = k % len(self)
        rec = self.records[k]
        m = 1 + self._semi_choice(k)
        return PairSample(
            ground=self.ground(k),
            aerial_pos=self._aerial(rec, 0),
            aerial_semi=self._aerial(rec, m),
            xy=self.locations_xy[k].copy(),
            semi_offset_xy=self.satellite_offsets_xy(k)[m],
            footprint_m=SAT_PX * METERS_PER_PIXEL[rec.city],
            key=f"vigor/{rec.city}/{rec.pano}",
        )

    def database(self, city: str) -> tuple[list[Path], np.ndarray]:
        """Retrieval database of a city: every satellite path and ``(N, 2)`` float64 centres
        (metres)."""
        if city not in self.city:
            raise VigorError(f"city {city!r} is not loaded; loaded: {list(self.city)}")
        c = self.city[city]
        return [self.root / city / "satellite" / s for s in c.satellites], c.satellite_xy.copy()


class VigorSubset:
    """Samples ``indices`` of a :class:`VigorDataset` (a :class:`~wag.data.pairs.PairDataset`)."""

    def __init__(self, ds: VigorDataset, indices: np.ndarray):
        self.ds, self.indices = ds, np.asarray(indices, dtype=np.int64)
        self.locations_xy = ds.locations_xy[self.indices]
        self.footprint_m = ds.footprint_m

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, k: int) -> PairSample:
        return self.ds[int(self.indices[k])]


def vigor_pair_dataset(data_conf: dict, split: str) -> VigorDataset | VigorSubset:
    """Training source ``data.source: vigor`` (registered with :func:`wag.nn.data.register_source`).

    ``data_conf`` keys: ``root`` (the VIGOR folder), ``protocol`` (``same`` | ``cross``, default
    ``same``), ``aerial_px``, ``pano_hw``, ``seed``, ``n_val``. ``train`` is the protocol's whole
    training split and ``test`` its whole test split; VIGOR has no validation split, so ``val``
    is a seeded subset of ``n_val`` samples of the test split (as VIGOR's authors validate on it).
    """
    root = data_conf.get("root")
    if not root:
        raise VigorError(
            "data.source 'vigor' needs data.root, the VIGOR folder "
            "(wag train ... --data vigor --root PATH)"
        )
    protocol = data_conf.get("protocol") or "same"
    ds = VigorDataset(
        root,
        "train" if split == "train" else "test",
        protocol,
        ground_size=tuple(int(v) for v in data_conf["pano_hw"]),
        aerial_size=int(data_conf["aerial_px"]),
        seed=int(data_conf.get("seed", 0)),
    )
    if split != "val":
        return ds
    n = min(int(data_conf.get("n_val") or len(ds)), len(ds))
    rng = np.random.default_rng([int(data_conf.get("seed", 0)), 7])
    return VigorSubset(ds, np.sort(rng.permutation(len(ds))[:n]))
