"""Seeded random generators and the hash that identifies a run's configuration (pure, no I/O).

Two independent streams per run, both derived from names and the seed number with SHA-256 (never
Python's randomised ``hash``), so a run is reproducible across processes and machines:

* the *scenario* streams, from ``(experiment, seed, purpose)`` with purpose ``"odometry"`` (the
  odometry noise) or ``"init"`` (the direction of the initial offset). They do not depend on the
  system, so for one seed WAG, the baseline and the ablation see the same noisy odometry and the
  same initial distribution (a paired comparison);
* the *filter* stream, from ``(experiment, system, seed)``: the initial particle draw, the motion
  noise and resampling.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np


def _word(key: object) -> int:
    return int.from_bytes(hashlib.sha256(str(key).encode("utf-8")).digest()[:8], "little")


def rng_for(*keys: object) -> np.random.Generator:
    """A generator seeded from ``keys`` (strings, ints) through SHA-256 and a SeedSequence."""
    return np.random.default_rng(np.random.SeedSequence([_word(k) for k in keys]))


def scenario_rng(experiment: str, seed: int, purpose: str) -> np.random.Generator:
    """Stream for the odometry noise (``purpose="odometry"``) or the initial offset direction
    (``purpose="init"``), shared across systems."""
    return rng_for("scenario", experiment, int(seed), purpose)


def filter_rng(experiment: str, system: str, seed: int) -> np.random.Generator:
    """Stream for the particle filter's own draws."""
    return rng_for("filter", experiment, system, int(seed))


def config_hash(conf: dict[str, Any], **extra: Any) -> str:
    """SHA-256 (hex, first 16 characters) of the canonical JSON of ``conf`` plus ``extra``
    (e.g. the checkpoint's sha256 and the world's version), so changing any of them redoes a run."""
    blob = json.dumps({"config": conf, **extra}, sort_keys=True, default=str).encode("utf-8")
    return hashlib.sha256(blob).hexdigest()[:16]


def offset_start(start_xy: np.ndarray, offset_m: float, rng: np.random.Generator) -> np.ndarray:
    """``(2,)`` float64: a point ``offset_m`` metres from ``start_xy`` in a uniform random direction
    (the paper's Chicago initialisation is centred 1.3 km from the true start)."""
    angle = rng.uniform(0.0, 2.0 * np.pi)
    return np.asarray(start_xy, dtype=np.float64) + offset_m * np.array(
        [np.cos(angle), np.sin(angle)]
    )


#: The most seeds one option may name (``--seeds``, ``--world-seeds``): a range is counted before
#: it is expanded, so ``0-99999999999`` is refused at once instead of filling the memory.
MAX_SEEDS = 10_000


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"3"``, ``"0,2,5-7"`` -> sorted unique seed numbers, at most
    :data:`MAX_SEEDS` of them."""
    seeds: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                lo, hi = (int(p) for p in part.split("-", 1))
                if hi < lo:
                    raise ValueError
            else:
                lo = hi = int(part)
        except ValueError:
            raise ValueError(
                f"bad seed range {part!r} in --seeds {text!r}; use e.g. 0-9 or 0,3,5-7"
            ) from None
        if hi - lo + 1 + len(seeds) > MAX_SEEDS:
            raise ValueError(
                f"--seeds {text!r} names more than {MAX_SEEDS:,} seeds (the range {part} is "
                f"{hi - lo + 1:,}); run at most {MAX_SEEDS:,} at a time, e.g. 0-{MAX_SEEDS - 1}"
            )
        seeds.update(range(lo, hi + 1))
    if not seeds or min(seeds) < 0:
        raise ValueError(f"--seeds {text!r} must name at least one seed >= 0, e.g. 0-9")
    return sorted(seeds)
