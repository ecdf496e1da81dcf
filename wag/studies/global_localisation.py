"""Global localisation (beyond the paper): the Chicago paths from no initial guess at all.

The experiments ``chicago-c1-global`` .. ``chicago-c3-global`` (``wag run global``) start from a
uniform prior over the whole map; :func:`run` makes the missing runs of WAG and the baseline with
either filter (the particle filter and the exact grid filter), without Rerun recordings, and
returns their summaries with a note saying which worlds and seeds they cover.
:func:`wag.figures.tables.global_frame` draws Table global from them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from wag.config import merge
from wag.studies import Noted
from wag.studies.runs import FULL_WORLDS, study_runs

#: The paths from a uniform prior (the experiment group ``global`` of ``wag run``).
GLOBAL_EXPERIMENTS = ("chicago-c1-global", "chicago-c2-global", "chicago-c3-global")
#: WAG and the baseline, with the particle filter and with the exact grid filter.
GLOBAL_SYSTEMS = ("wag", "baseline", "wag-grid", "baseline-grid")
#: Filter seeds of full mode (in each of :data:`wag.studies.runs.FULL_WORLDS`).
GLOBAL_SEEDS = (0, 1)
#: Quick mode's path (each run drives its route again: one path keeps quick mode in seconds).
QUICK_EXPERIMENTS = ("chicago-c1-global",)

#: :func:`run`'s settings: quick mode (:data:`QUICK_EXPERIMENTS`, seed 0 of world 0, few
#: particles and steps, the synthetic similarity), the runs folder, the experiments (``None``:
#: all three paths, quick mode's one), systems, filter seeds and world seeds (full mode), and
#: progress bars.
DEFAULT_CONF: dict[str, Any] = {
    "quick": False,
    "runs_dir": "runs",
    "experiments": None,
    "systems": GLOBAL_SYSTEMS,
    "seeds": GLOBAL_SEEDS,
    "worlds": FULL_WORLDS,
    "progress": True,
}


def run(conf: Mapping[str, Any] | None = None) -> Noted:
    """The global-localisation runs (``conf`` merged over :data:`DEFAULT_CONF`), made where
    missing (:func:`wag.studies.runs.study_runs`, no Rerun recordings): one summary row per run
    (``data``) and the note of the table (which runs it covers)."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.global_localisation.run")
    quick = bool(c["quick"])
    experiments = c["experiments"] or (QUICK_EXPERIMENTS if quick else GLOBAL_EXPERIMENTS)
    summaries = study_runs(c, experiments, c["systems"])
    if quick:
        mode = (
            "quick mode: synthetic similarity, few particles and steps, C-1 only, world 0, seed 0"
        )
    else:
        worlds, seeds = _span(c["worlds"]), _span(c["seeds"])
        mode = f"unseen world seeds {worlds} x filter seeds {seeds}"
    return Noted(summaries, mode)


def _span(values: Any) -> str:
    """``(0, 1, 2)`` -> ``"0-2"``; a single value or a gapped set as a list."""
    v = sorted(int(x) for x in values)
    if len(v) > 1 and v == list(range(v[0], v[-1] + 1)):
        return f"{v[0]}-{v[-1]}"
    return ", ".join(map(str, v))
