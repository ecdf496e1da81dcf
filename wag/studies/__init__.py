"""The studies behind the figures and tables: each module runs experiments, trains or evaluates
for one figure or table and returns its results (a data frame or a dataclass, cached where the
work is long); :mod:`wag.figures` draws them and ``wag figures`` wires the two together.

Nothing here is needed to localise: the library's online path is :mod:`wag.localizer`.

One module per study, each with the uniform entry point ``run(conf) -> results``: ``conf`` is a
plain dict merged strictly over the module's ``DEFAULT_CONF`` (:func:`wag.config.merge`: an
unknown key is an error naming the valid ones), the results a data frame, a dict or a dataclass,
cached where the study caches them (runs under the runs folder, embeddings and fits in the data
root's caches). The studies' own functions keep their names; ``run`` is the one door that every
study has. :mod:`wag.figures` draws the results and runs nothing; ``wag figures``
(:mod:`wag.cli.figures_groups`) calls the studies, then the drawing.

Modules: :mod:`~wag.studies.runs` (the experiment runs the figures read, their per-step curves
and clouds, the overview maps), :mod:`~wag.studies.synthetic` (quick mode's stand-in for the
network), :mod:`~wag.studies.losses` (the loss ablation), :mod:`~wag.studies.measurement` (the
measurement models' validation pairs), :mod:`~wag.studies.sensitivity` (sigma and beta sweeps),
:mod:`~wag.studies.offsets` (the similarity around the agent), :mod:`~wag.studies.chicago` and
:mod:`~wag.studies.singapore` (the runs behind the paths' figures; the particle filter against
the grid filter), :mod:`~wag.studies.global_localisation` (the paths from no initial guess),
:mod:`~wag.studies.compute` (similarity timings), :mod:`~wag.studies.scale` (maps up to a
country), :mod:`~wag.studies.ivf` (an approximate ``max(s)``),
:mod:`~wag.studies.frontier` (accuracy against storage), :mod:`~wag.studies.diagnose` (the
networks' measurements along the routes), :mod:`~wag.studies.vigor_protocols` (VIGOR's two
protocols on the city styles).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Noted:
    """A study's results with a note saying where they come from (the table's note)."""

    #: the results: rows (list of dicts) or a data frame
    data: Any
    #: one or two sentences: the mode, the worlds and seeds, the source file
    note: str
