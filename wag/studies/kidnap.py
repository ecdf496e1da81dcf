"""Lost and found: a kidnapped agent, and what recovery costs an ordinary run.

The experiments ``chicago-c{1,2,3}-kidnap`` drive the Chicago paths from the paper's 2.97 km
prior; at step 60 the true position jumps 2 to 5 km (:mod:`wag.world.kidnap`) and the odometry
is not told. :func:`run` makes the missing runs of :data:`KIDNAP_SYSTEMS` (WAG with divergence
detection and sensor resetting, :mod:`wag.filter.recovery`; WAG without; the grid filter with a
mixing floor) on the unseen worlds, and :func:`ordinary` the runs of ``wag`` and ``wag-recover``
on the ordinary paths, which say what recovery costs when nothing happens.
:func:`wag.figures.tables.kidnap_frame` and :func:`wag.figures.tables.kidnap_cost_frame` draw
the tables, :func:`wag.figures.runs.fig_kidnap` the error around the kidnapping.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from wag.config import merge
from wag.studies import Noted
from wag.studies.global_localisation import _span
from wag.studies.runs import CHICAGO_EXPERIMENTS, FULL_WORLDS, QUICK_OVERRIDES, study_runs

#: The kidnap experiments (the experiment group ``kidnap`` of ``wag run``).
KIDNAP_EXPERIMENTS = tuple(f"chicago-c{k}-kidnap" for k in (1, 2, 3))
#: The systems compared, in the table's order.
KIDNAP_SYSTEMS = ("wag-recover", "wag", "wag-grid-floor")
#: The ordinary runs' systems (what recovery costs when nothing happens).
COST_SYSTEMS = ("wag", "wag-recover")
#: Filter seeds of full mode (in each of :data:`wag.studies.runs.FULL_WORLDS`).
KIDNAP_SEEDS = (0, 1, 2)
#: The targets: back within one tile in at most this many steps after the kidnapping.
RECOVERY_TARGET_STEPS = 25
#: Quick mode: C-2, kidnapped at step 12 of 30, a small filter on the synthetic similarity.
QUICK_EXPERIMENTS = ("chicago-c2-kidnap",)
QUICK_KIDNAP: dict[str, Any] = {
    **QUICK_OVERRIDES,
    "max_steps": 30,
    "kidnap": {"step": 12, "min_m": 2000.0, "max_m": 5000.0},
}

#: :func:`run`'s settings: quick mode, the runs folder, the experiments (``None``: all, quick
#: mode's one), systems, filter seeds and world seeds (full mode), progress bars.
DEFAULT_CONF: dict[str, Any] = {
    "quick": False,
    "runs_dir": "runs",
    "experiments": None,
    "systems": KIDNAP_SYSTEMS,
    "seeds": KIDNAP_SEEDS,
    "worlds": FULL_WORLDS,
    "progress": True,
}


def run(conf: Mapping[str, Any] | None = None) -> Noted:
    """The kidnap runs (``conf`` merged over :data:`DEFAULT_CONF`), made where missing: one
    summary row per run (``data``) and the note of the table."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.kidnap.run")
    quick = bool(c["quick"])
    experiments = c["experiments"] or (QUICK_EXPERIMENTS if quick else KIDNAP_EXPERIMENTS)
    systems = [s for s in c["systems"] if not (quick and s == "wag-grid-floor")]
    summaries = study_runs(c, experiments, systems, not quick, QUICK_KIDNAP)
    return Noted(summaries, _mode(quick, c, "kidnapped at step 12 of 30"))


def ordinary(conf: Mapping[str, Any] | None = None) -> Noted:
    """The ordinary Chicago runs of :data:`COST_SYSTEMS` (with and without recovery), made where
    missing, on the same worlds and seeds as :func:`run`."""
    c = merge({**DEFAULT_CONF, "systems": COST_SYSTEMS}, conf, where="wag.studies.kidnap.ordinary")
    quick = bool(c["quick"])
    paths = CHICAGO_EXPERIMENTS[1:2] if quick else CHICAGO_EXPERIMENTS
    summaries = study_runs(c, paths, c["systems"])
    return Noted(summaries, _mode(quick, c, "the first 20 steps"))


def _mode(quick: bool, c: Mapping[str, Any], what: str) -> str:
    if quick:
        return (
            f"quick mode: synthetic similarity, few particles, C-2 only ({what}), world 0, seed 0"
        )
    return f"unseen world seeds {_span(c['worlds'])} x filter seeds {_span(c['seeds'])}"
