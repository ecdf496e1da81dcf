"""The runs behind the Singapore figure and table (notebook 04): the paper's systems on the
Singapore path, and the views of one WAG run that Fig. sing_path draws
(:mod:`wag.figures.cities`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wag.config import merge
from wag.studies.runs import cached_map, clouds, ensure_runs

#: Size of the overview map (px).
MAP_PX = 1024


def singapore_systems(quick: bool) -> list[str]:
    """The systems of Table sing_acc: the paper's, dead reckoning, and in full mode ``wag-fine``
    (the fine stage embeds crops with a real network; quick mode's similarity is synthetic)."""
    return ["wag", "baseline", "no-trinomial", "odometry"] + ([] if quick else ["wag-fine"])


@dataclass(frozen=True)
class SingaporeViews:
    """One WAG run of the Singapore path on the world's map."""

    #: the filter seed shown
    seed: int
    #: the overview map and its bounds ``(x_min, y_min, x_max, y_max)``, east/north metres
    image: np.ndarray | None
    bounds: tuple[float, float, float, float]
    #: ``(T, 2)`` true path and WAG's estimate, east/north metres
    truth_xy: np.ndarray
    estimate_xy: np.ndarray


def singapore_views(
    summaries: pd.DataFrame, runs_dir: Path, quick: bool, seed: int | None = None
) -> SingaporeViews:
    """The views of one seed (``seed``, default the lowest) of the WAG runs in ``summaries``."""
    from wag.world.world import world_for

    world = world_for("singapore", 0)
    rows = summaries[(summaries["experiment"] == "singapore") & (summaries["system"] == "wag")]
    seed = int(rows["seed"].min()) if seed is None else int(seed)
    wag = clouds(runs_dir, "singapore", "wag", seed)
    image = cached_map("singapore", MAP_PX, quick)
    return SingaporeViews(seed, image, world.grid.bounds, wag["truth_xy"], wag["estimate_xy"])


@dataclass(frozen=True)
class SingaporeResults:
    """:func:`run`'s results: the runs' summaries and the views of one WAG run."""

    summaries: pd.DataFrame
    views: SingaporeViews


#: :func:`run`'s settings: quick mode, the runs folder, the systems (``None``:
#: :func:`singapore_systems`), the filter seeds (``None``: those found, else
#: :data:`wag.studies.runs.FULL_SEEDS`), progress bars, the seed the map shows (``None``: the
#: lowest).
DEFAULT_CONF: dict[str, Any] = {
    "quick": False,
    "runs_dir": "runs",
    "systems": None,
    "seeds": None,
    "progress": True,
    "seed": None,
}


def run(conf: Mapping[str, Any] | None = None) -> SingaporeResults:
    """The Singapore study (``conf`` merged over :data:`DEFAULT_CONF`): the runs, made where
    missing (:func:`wag.studies.runs.ensure_runs`), and their views."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.singapore.run")
    runs_dir, quick = Path(c["runs_dir"]), c["quick"]
    systems = singapore_systems(quick) if c["systems"] is None else list(c["systems"])
    summaries = ensure_runs(
        ["singapore"], systems, runs_dir, quick, seeds=c["seeds"], progress=c["progress"]
    )
    return SingaporeResults(summaries, singapore_views(summaries, runs_dir, quick, c["seed"]))
