"""The paper's experiments: presets, one run per (experiment, system, seed), results tables.

    >>> from wag.experiments import make_config, run_experiment, results_text
    >>> conf = make_config("chicago-c1", "wag", {"n_particles": 20_000})
    >>> summary_json = run_experiment(conf, seed=0, runs_dir="runs", rerun=False)
    >>> print(results_text("runs"))

Per-step tables are ``runs/<experiment>/<system>-seed<k>.parquet``, summaries ``.json``, the
first and last particle clouds ``-clouds.npz`` and the Rerun recordings ``.rrd``:
:func:`load_run` reads one run, :func:`load_steps` many per-step tables in one frame,
:func:`load_summaries` every summary.
"""

from typing import TYPE_CHECKING

from wag._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: PEP 562)
_EXPORTS = {
    "STEP_COLUMNS": "wag.filter.steps",
    "RunInputs": "wag.experiments.loop",
    "track_route": "wag.experiments.loop",
    "DEFAULTS": "wag.system.presets",
    "EXPERIMENTS": "wag.system.presets",
    "PAPER_CHICAGO": "wag.system.presets",
    "PAPER_SINGAPORE": "wag.system.presets",
    "SYSTEMS": "wag.system.presets",
    "make_config": "wag.system.presets",
    "paper_value": "wag.system.presets",
    "RunData": "wag.experiments.results",
    "load_run": "wag.experiments.results",
    "load_steps": "wag.experiments.results",
    "initial_distribution": "wag.experiments.runner",
    "run_experiment": "wag.experiments.runner",
    "run_many": "wag.experiments.runner",
    "run_paths": "wag.experiments.runfiles",
    "config_hash": "wag.system.seeding",
    "filter_rng": "wag.system.seeding",
    "parse_seeds": "wag.system.seeding",
    "scenario_rng": "wag.system.seeding",
    "aggregate": "wag.experiments.table",
    "format_results": "wag.experiments.table",
    "load_summaries": "wag.experiments.table",
    "results_text": "wag.experiments.table",
    "run_metrics": "wag.filter.steps",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # what static tools see
    from wag.experiments.loop import RunInputs, track_route
    from wag.experiments.results import RunData, load_run, load_steps
    from wag.experiments.runfiles import run_paths
    from wag.experiments.runner import initial_distribution, run_experiment, run_many
    from wag.experiments.table import aggregate, format_results, load_summaries, results_text
    from wag.filter.steps import STEP_COLUMNS, run_metrics
    from wag.system.presets import (
        DEFAULTS,
        EXPERIMENTS,
        PAPER_CHICAGO,
        PAPER_SINGAPORE,
        SYSTEMS,
        make_config,
        paper_value,
    )
    from wag.system.seeding import config_hash, filter_rng, parse_seeds, scenario_rng
