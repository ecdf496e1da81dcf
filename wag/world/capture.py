"""Captures: the conditions under which one set of images was taken.

The aerial tiles are one capture (``"aerial"``); the panoramas come from ``n_ground`` ground
captures (``0 .. n_ground - 1``). Each capture draws, from ``(seed, capture)``, its sun
azimuth/elevation, per-channel colour balance, exposure, gamma, haze, sensor noise, vegetation
season, which transient cars stand at the curbs and which buildings changed (another material
and height). Every deviation from the base conditions is ``difficulty * knob * z`` with ``z``
a fixed uniform draw in ``[-1, 1]``, so ``difficulty = 0`` makes every capture identical and
the deviations grow linearly with it. Knobs: the ``capture`` section of
:mod:`wag.world.config`.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from wag.world import pmath as pm
from wag.world.plan import seeded_rng


@dataclass(frozen=True)
class Capture:
    """Conditions of one capture (see module doc). Angles in degrees; colours linear 0..1."""

    key: str
    salt: int  # 16-bit word mixed into per-object draws of this capture
    sun_az_deg: float
    sun_el_deg: float
    gain: tuple[float, float, float]
    exposure: float
    gamma: float
    haze: float
    noise_std: float  # uint8 units
    season: float  # 0 = summer green .. 1 = autumn/dry
    car_density: float
    transient_density: float
    change_frac: float
    noise_offset: tuple[int, int]  # where this capture reads the shared noise texture

    @property
    def sun_dir(self) -> np.ndarray:
        """``(2,)`` unit vector (east, north) towards the sun, horizontal."""
        a = math.radians(self.sun_az_deg)
        return np.array([pm.sin(a), pm.cos(a)])


#: Prefixes of per-sample capture variants (``"aerial@K"``, ``"ground@K"`` for any int K >= 0):
#: conditions drawn like the world's own captures but independently for each key, so training can
#: randomise the conditions per sample rather than per world (issue: unseen worlds).
VARIANT_KINDS = ("aerial", "ground")


def capture_key(capture: str | int) -> str:
    """Canonical key of a capture: ``"aerial"``, ``"ground<i>"`` (an int ``i >= 0``), or a
    per-sample variant ``"aerial@K"`` / ``"ground@K"``."""
    if capture == "aerial":
        return "aerial"
    if isinstance(capture, (int, np.integer)) and not isinstance(capture, bool) and capture >= 0:
        return f"ground{int(capture)}"
    if isinstance(capture, str) and "@" in capture:
        kind, _, k = capture.partition("@")
        if kind in VARIANT_KINDS and k.isdigit():
            return f"{kind}@{int(k)}"
    raise ValueError(
        f"capture must be 'aerial', a ground capture index >= 0, or a variant 'aerial@K' / "
        f"'ground@K' with an integer K >= 0; got {capture!r}"
    )


def is_variant(capture: str | int) -> bool:
    """Whether ``capture`` is a per-sample variant (``"aerial@K"`` or ``"ground@K"``)."""
    return "@" in capture_key(capture)


def is_ground(capture: str | int) -> bool:
    """Whether ``capture`` is a ground capture (an index or a ``"ground@K"`` variant)."""
    return capture_key(capture).startswith("ground")


def make_capture(cap_conf: dict, difficulty: float, seed: int, capture: str | int) -> Capture:
    """Draw the conditions of ``capture`` (``"aerial"`` or a ground index) for a world seed."""
    key = capture_key(capture)
    word = zlib.crc32(key.encode())
    rng = seeded_rng(seed, 505, word)
    z = rng.uniform(-1.0, 1.0, 12)
    d = float(difficulty)
    c = cap_conf
    # the aerial capture is taken from above at mid-day; ground captures spread around it
    gain = tuple(float(1.0 + d * c["gain_amp"] * z[2 + k]) for k in range(3))
    return Capture(
        key=key,
        salt=int(word & 0xFFFF) if d > 0 else 0,
        sun_az_deg=float(c["sun_az_deg"] + d * c["sun_az_amp_deg"] * z[0]),
        sun_el_deg=float(np.clip(c["sun_el_deg"] + d * c["sun_el_amp_deg"] * z[1], 12.0, 80.0)),
        gain=gain,  # type: ignore[arg-type]
        exposure=float(1.0 + d * c["exposure_amp"] * z[5]),
        gamma=float(1.0 + d * c["gamma_amp"] * z[6]),
        haze=float(max(0.0, d * c["haze_amp"] * (0.5 + 0.5 * z[7]))),
        noise_std=float(c["noise_std"] * min(d, 3.0)),
        season=float(np.clip(0.5 * d * c["season_amp"] * (1.0 + z[8]), 0.0, 1.0)),
        car_density=float(c["car_density"]),
        transient_density=float(np.clip(d * c["transient_density"], 0.0, 1.0)),
        change_frac=float(np.clip(d * c["change_frac"], 0.0, 1.0)),
        noise_offset=(int(rng.integers(0, 4096)), int(rng.integers(0, 4096))) if d > 0 else (0, 0),
    )


def mix16(a: np.ndarray, salt: int) -> np.ndarray:
    """A 16-bit hash of per-object words and a capture salt (uint32 array in ``[0, 65536)``)."""
    h = (np.asarray(a, dtype=np.uint32) * np.uint32(0x9E3779B1)) ^ np.uint32(
        (salt * 0x85EBCA77) & 0xFFFFFFFF
    )
    h ^= h >> np.uint32(15)
    h = h * np.uint32(0x2C1B3C6D)
    h ^= h >> np.uint32(12)
    return (h >> np.uint32(16)) & np.uint32(0xFFFF)


def changed_mask(obj: np.ndarray, cap: Capture) -> np.ndarray:
    """Which objects (by their 16-bit word) are changed in this capture."""
    if cap.change_frac <= 0:
        return np.zeros(np.shape(obj), bool)
    return (mix16(obj, cap.salt) < int(cap.change_frac * 65536)) & (np.asarray(obj) > 0)


def cars_present(hashes: np.ndarray, cap: Capture) -> np.ndarray:
    """Which car slots hold a car in this capture: the static ones plus the transient draw."""
    h = np.asarray(hashes).astype(np.uint32)
    static = h < int(cap.car_density * 65536)
    transient = mix16(h, cap.salt ^ 0x5A5A) < int(cap.transient_density * 65536)
    return static | transient
