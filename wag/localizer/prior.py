"""What the localiser knows before the first panorama: :class:`Prior`.

Three kinds, the experiments' initial distributions (:func:`wag.filter.tracker.init_filter`):

* ``Prior.gaussian(xy, sigma_m)``: ``N(xy, sigma_m^2 I)`` about a rough position (a GPS fix,
  the last known position), east/north metres of the tile database's frame;
  ``Prior.gaussian_latlon((lat, lon), sigma_m)`` takes it in degrees;
* ``Prior.exact(xy)`` (or ``exact_latlon``): the start is known (the paper's Singapore start);
* ``Prior.uniform()``: nothing is known, the whole map (global localisation).

On the command line (``wag localize --prior``) a prior is written as ``uniform``,
``gaussian:X,Y,SIGMA_M``, ``gaussian-latlon:LAT,LON,SIGMA_M``, ``exact:X,Y`` or
``exact-latlon:LAT,LON`` (:meth:`Prior.parse`, :meth:`Prior.spec`).

A camera localiser (a limited field of view, :class:`~wag.localizer.Localizer` with a pinhole
camera) also estimates its heading, which starts uniform over 360 degrees unless the prior gives
it: ``Prior.gaussian(xy, 300.0).with_compass(90.0, 10.0)`` (a compass reading of 90 degrees,
clockwise from north, with a 10-degree standard deviation; ReWAG's compass variant), written
``gaussian:X,Y,SIGMA_M+compass:DEG,SIGMA_DEG`` on the command line. The heading is the camera's
(the direction its optical axis faces), the one the localiser estimates.

A prior must fit the map (:meth:`Prior.check_on`, which the :class:`~wag.localizer.Localizer`
calls): its centre at most a map diagonal off it (a Gaussian's, :data:`REACH_SIGMAS` standard
deviations more), a Gaussian no wider than :data:`WIDEST_MAPS` map diagonals; otherwise no
particle would reach the map, and the estimates would be numbers far off the Earth.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from wag.errors import UserError
from wag.geo import LocalFrame, TileGrid

KINDS = ("gaussian", "exact", "uniform")
SPEC_HELP = (
    "uniform | gaussian:X,Y,SIGMA_M | gaussian-latlon:LAT,LON,SIGMA_M | exact:X,Y | "
    "exact-latlon:LAT,LON (X, Y east/north metres of the tile database's frame), optionally "
    "followed by +compass:DEG,SIGMA_DEG (a camera's heading, degrees clockwise from north)"
)
#: How far off the map a prior's centre may lie, in map diagonals (the experiments centre their
#: Gaussian up to 1.3 km from the start, which may be off a small map) ...
MARGIN_MAPS = 1.0
#: ... plus this many standard deviations of a Gaussian prior.
REACH_SIGMAS = 3.0
#: The widest Gaussian prior, in diagonals of the map (wider: use ``uniform``).
WIDEST_MAPS = 10.0


@dataclass(frozen=True)
class Prior:
    """The initial distribution of the filter (see the module doc).

    Attributes:
        kind: ``"gaussian"``, ``"exact"`` or ``"uniform"``.
        center: ``(x, y)`` east/north metres, or ``(lat, lon)`` degrees when ``latlon``;
            ``None`` for ``uniform``.
        sigma_m: the Gaussian's standard deviation per axis, metres (``gaussian`` only).
        latlon: ``center`` is in degrees (converted with the database's frame).
        heading_deg: a compass reading of the camera's heading, degrees clockwise from north
            (a camera localiser's; ``None``: the heading is unknown, uniform over 360 degrees).
        heading_sigma_deg: the compass's standard deviation, degrees (``0``: the heading is
            known); only with ``heading_deg``.
    """

    kind: str
    center: tuple[float, float] | None = None
    sigma_m: float | None = None
    latlon: bool = False
    heading_deg: float | None = None
    heading_sigma_deg: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"prior kind must be one of {KINDS}; got {self.kind!r}")
        self._check_heading()
        if self.kind == "uniform":
            if self.center is not None or self.sigma_m is not None:
                raise ValueError("a uniform prior takes no center and no sigma_m")
            return
        c = _pair(self.center, "prior center")
        object.__setattr__(self, "center", c)
        if self.latlon and not (-90 <= c[0] <= 90 and -180 <= c[1] <= 180):
            raise ValueError(
                f"prior center {c}: latitude must be in [-90, 90], longitude in [-180, 180] degrees"
            )
        if self.kind == "gaussian":
            s = self.sigma_m
            if isinstance(s, bool) or not isinstance(s, int | float) or not (0 < s < math.inf):
                raise ValueError(f"prior sigma_m must be a positive number of metres; got {s!r}")
            object.__setattr__(self, "sigma_m", float(s))
        elif self.sigma_m is not None:
            raise ValueError("an exact prior takes no sigma_m")

    def _check_heading(self) -> None:
        """The compass reading: a finite number of degrees (stored in ``[0, 360)``) with a
        finite sigma >= 0, or neither."""
        h, s = self.heading_deg, self.heading_sigma_deg
        if h is None:
            if s is not None:
                raise ValueError("prior heading_sigma_deg needs heading_deg (a compass reading)")
            return
        if not (_is_real(h) and math.isfinite(h)):
            raise ValueError(f"prior heading_deg must be a finite number of degrees; got {h!r}")
        s = 0.0 if s is None else s
        if not (_is_real(s) and 0 <= s < math.inf):
            raise ValueError(f"prior heading_sigma_deg must be a number of degrees >= 0; got {s!r}")
        object.__setattr__(self, "heading_deg", float(h) % 360.0)
        object.__setattr__(self, "heading_sigma_deg", float(s))

    # -- constructors -------------------------------------------------------------------------
    @classmethod
    def gaussian(cls, xy: Any, sigma_m: float) -> Prior:
        """``N(xy, sigma_m^2 I)``: ``xy`` ``(2,)`` east/north metres, ``sigma_m`` metres."""
        return cls("gaussian", _pair(xy, "xy"), sigma_m)

    @classmethod
    def gaussian_latlon(cls, latlon: Any, sigma_m: float) -> Prior:
        """``N(xy(latlon), sigma_m^2 I)``: ``latlon`` ``(2,)`` degrees, ``sigma_m`` metres."""
        return cls("gaussian", _pair(latlon, "latlon"), sigma_m, latlon=True)

    @classmethod
    def exact(cls, xy: Any) -> Prior:
        """Every particle at ``xy`` ``(2,)`` east/north metres."""
        return cls("exact", _pair(xy, "xy"))

    @classmethod
    def exact_latlon(cls, latlon: Any) -> Prior:
        """Every particle at ``latlon`` ``(2,)`` degrees."""
        return cls("exact", _pair(latlon, "latlon"), latlon=True)

    @classmethod
    def uniform(cls) -> Prior:
        """Uniform over the whole map."""
        return cls("uniform")

    def with_compass(self, heading_deg: float, sigma_deg: float = 0.0) -> Prior:
        """This prior with the camera's heading from a compass: ``N(heading_deg, sigma_deg^2)``
        degrees clockwise from north (``sigma_deg = 0``: known exactly)."""
        return replace(self, heading_deg=heading_deg, heading_sigma_deg=sigma_deg)

    @classmethod
    def from_init(cls, init: dict[str, Any]) -> Prior:
        """From an experiment's initial distribution (:func:`wag.experiments.runner.
        initial_distribution`, the ``init`` of a run's summary or a drive's ``drive.json``),
        with its ``heading`` (:func:`wag.experiments.runner.initial_heading`: ``{"kind":
        "uniform"}`` or ``{"kind": "compass", "mean_deg": d, "sigma_deg": s}``) when it has
        one."""
        kind = init.get("kind")
        if kind == "gaussian":
            prior = cls.gaussian(init["mean_xy"], init["sigma_m"])
        elif kind == "exact":
            prior = cls.exact(init["xy"])
        elif kind == "uniform":
            prior = cls.uniform()
        else:
            raise ValueError(f"init kind must be one of {KINDS}; got {kind!r}")
        heading = init.get("heading") or {"kind": "uniform"}
        if heading.get("kind") == "compass":
            return prior.with_compass(heading["mean_deg"], heading["sigma_deg"])
        if heading.get("kind") != "uniform":
            raise ValueError(f"init heading kind must be 'uniform' or 'compass'; got {heading!r}")
        return prior

    @classmethod
    def parse(cls, text: str) -> Prior:
        """A prior from its command-line form (module doc); a bad one is a :class:`UserError`."""
        where, _, compass = str(text).strip().partition("+")
        prior = cls._parse_position(where, text)
        if not compass:
            return prior
        head, _, rest = compass.partition(":")
        try:
            values = [float(v) for v in rest.split(",")] if rest else []
            if head != "compass" or len(values) != 2:
                raise ValueError("the heading is +compass:DEG,SIGMA_DEG")
            return prior.with_compass(values[0], values[1])
        except ValueError as exc:
            raise UserError(f"--prior {text!r}: {exc}; write it as {SPEC_HELP}") from None

    @classmethod
    def _parse_position(cls, where: str, text: str) -> Prior:
        """The position part of :meth:`parse` (before any ``+compass``)."""
        head, _, rest = where.partition(":")
        want = {"gaussian": 3, "gaussian-latlon": 3, "exact": 2, "exact-latlon": 2, "uniform": 0}
        if head not in want or (want[head] == 0) != (not rest):
            raise UserError(f"--prior {text!r}: write it as {SPEC_HELP}")
        try:
            values = [float(v) for v in rest.split(",")] if rest else []
            if len(values) != want[head]:
                raise ValueError(f"{head} takes {want[head]} numbers, got {len(values)}")
            if head == "uniform":
                return cls.uniform()
            if head.startswith("gaussian"):
                return cls("gaussian", tuple(values[:2]), values[2], head.endswith("latlon"))
            return cls("exact", tuple(values), latlon=head.endswith("latlon"))
        except ValueError as exc:
            raise UserError(f"--prior {text!r}: {exc}; write it as {SPEC_HELP}") from None

    # -- use ----------------------------------------------------------------------------------
    def spec(self) -> str:
        """The command-line form (:meth:`parse` reads it back to an equal prior)."""
        compass = ""
        if self.heading_deg is not None:
            compass = f"+compass:{self.heading_deg!r},{self.heading_sigma_deg!r}"
        if self.kind == "uniform":
            return "uniform" + compass
        name = self.kind + ("-latlon" if self.latlon else "")
        values = [*self.center] + ([self.sigma_m] if self.kind == "gaussian" else [])
        return f"{name}:{','.join(repr(float(v)) for v in values)}{compass}"

    def center_xy(self, frame: LocalFrame | None) -> np.ndarray | None:
        """``(2,)`` float64 east/north metres of the center (``None`` for ``uniform``); a
        lat/lon center needs the database's ``frame``."""
        if self.center is None:
            return None
        if not self.latlon:
            return np.asarray(self.center, dtype=np.float64)
        if frame is None:
            raise UserError(
                f"prior {self.spec()}: a lat/lon prior needs a tile database with a lat/lon "
                "frame; give the centre in metres (gaussian:X,Y,SIGMA_M or exact:X,Y)"
            )
        return np.asarray(frame.xy_of_latlon(np.asarray([self.center]))[0], dtype=np.float64)

    def check_on(self, grid: TileGrid, frame: LocalFrame | None = None) -> None:
        """A :class:`UserError` unless the prior fits ``grid``'s map (module doc)."""
        if self.kind == "uniform":
            return
        x, y = self.center_xy(frame)
        x0, y0, x1, y1 = grid.bounds
        off_m = math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1))
        diagonal_m = math.hypot(x1 - x0, y1 - y0)
        sigma = float(self.sigma_m) if self.kind == "gaussian" else 0.0
        reach_m = MARGIN_MAPS * diagonal_m + REACH_SIGMAS * sigma
        if off_m > reach_m:
            what = "the start" if self.kind == "exact" else "its centre"
            raise UserError(
                f"prior {self.spec()}: {what} ({x:.6g}, {y:.6g}) m lies {off_m:.3g} m outside "
                f"the map (x {x0:g} to {x1:g} m, y {y0:g} to {y1:g} m of the tile database's "
                f"frame), more than the {reach_m:.3g} m allowed (a map diagonal"
                f"{f' + {REACH_SIGMAS:g} sigma' if sigma else ''}); give a position near the "
                "map, or --prior uniform"
            )
        if sigma > WIDEST_MAPS * diagonal_m:
            raise UserError(
                f"prior {self.spec()}: sigma {sigma:.3g} m is wider than {WIDEST_MAPS:g} maps "
                f"({WIDEST_MAPS * diagonal_m:.3g} m), so almost no particle would start on it; "
                "use --prior uniform"
            )

    def init(self, frame: LocalFrame | None = None) -> dict[str, Any]:
        """The filter's initial distribution (:func:`wag.filter.tracker.init_filter`), with a
        ``heading`` (a pose filter's: ``{"kind": "compass", "mean_deg", "sigma_deg"}``) when the
        prior has a compass reading."""
        if self.kind == "uniform":
            out: dict[str, Any] = {"kind": "uniform"}
        elif self.kind == "exact":
            out = {"kind": "exact", "xy": self.center_xy(frame)}
        else:
            out = {"kind": "gaussian", "mean_xy": self.center_xy(frame), "sigma_m": self.sigma_m}
        if self.heading_deg is not None:
            out["heading"] = {
                "kind": "compass",
                "mean_deg": self.heading_deg,
                "sigma_deg": self.heading_sigma_deg,
            }
        return out


def _is_real(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, numbers.Real)


def _pair(value: Any, name: str) -> tuple[float, float]:
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be two numbers; got {value!r}") from None
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be two finite numbers; got {value!r}")
    return float(a[0]), float(a[1])
