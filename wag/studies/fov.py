"""A limited field of view and an unknown heading (issue 28; ReWAG, Downes et al. 2023).

The experiments ``chicago-c{1,2,3}-fov90`` and ``-fov72`` drive the Chicago paths with a
forward-facing pinhole camera from the paper's 2.97 km prior and an unknown heading.
:func:`run` makes the missing runs of the camera systems (:data:`FOV_SYSTEMS`: the pose-aware
``rewag`` from a uniform heading and from a noisy compass, the naive ``fov-agnostic``, the
360-degree ``wag`` as the upper bound and dead reckoning as the floor) on the unseen worlds, and
returns their summaries with the note of the table; :func:`wag.figures.tables.fov_frame` draws
Table fov from them.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from wag.config import merge
from wag.studies import Noted
from wag.studies.global_localisation import _span
from wag.studies.runs import FULL_WORLDS, ensure_runs

#: The camera experiments (the experiment group ``fov`` of ``wag run``).
FOV_EXPERIMENTS = tuple(f"chicago-c{k}-fov{f}" for f in (90, 72) for k in (1, 2, 3))
#: The systems compared, in the table's order.
FOV_SYSTEMS = ("rewag", "rewag-compass", "fov-agnostic", "wag", "odometry")
#: Filter seeds of full mode (in each of :data:`wag.studies.runs.FULL_WORLDS`).
FOV_SEEDS = (0, 1, 2)
#: Quick mode's path: C-1 with the 90-degree camera.
QUICK_EXPERIMENTS = ("chicago-c1-fov90",)

#: :func:`run`'s settings: quick mode (:data:`QUICK_EXPERIMENTS`, seed 0 of world 0, few
#: particles and steps, the synthetic similarity), the runs folder, the experiments (``None``:
#: every camera experiment, quick mode's one), systems, filter seeds and world seeds (full
#: mode), and progress bars.
DEFAULT_CONF: dict[str, Any] = {
    "quick": False,
    "runs_dir": "runs",
    "experiments": None,
    "systems": FOV_SYSTEMS,
    "seeds": FOV_SEEDS,
    "worlds": FULL_WORLDS,
    "progress": True,
}


def run(conf: Mapping[str, Any] | None = None) -> Noted:
    """The camera runs (``conf`` merged over :data:`DEFAULT_CONF`), made where missing
    (:func:`wag.studies.runs.ensure_runs`, no Rerun recordings but the first): one summary row
    per run (``data``) and the note of the table (which runs it covers)."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.fov.run")
    quick = bool(c["quick"])
    experiments = c["experiments"] or (QUICK_EXPERIMENTS if quick else FOV_EXPERIMENTS)
    summaries = ensure_runs(
        experiments,
        c["systems"],
        Path(c["runs_dir"]),
        quick,
        seeds=None if quick else c["seeds"],
        progress=c["progress"],
        worlds=c["worlds"],
        rerun=not quick,
    )
    if quick:
        mode = (
            "quick mode: synthetic similarity, few particles and steps, C-1 only, world 0, seed 0"
        )
    else:
        mode = f"unseen world seeds {_span(c['worlds'])} x filter seeds {_span(c['seeds'])}"
    return Noted(summaries, mode)
