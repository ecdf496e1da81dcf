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

from wag.experiments.loop import STEP_COLUMNS, RunInputs, localize
from wag.experiments.presets import (
    DEFAULTS,
    EXPERIMENTS,
    PAPER_CHICAGO,
    PAPER_SINGAPORE,
    SYSTEMS,
    make_config,
    paper_value,
)
from wag.experiments.results import RunData, load_run, load_steps
from wag.experiments.runner import run_experiment, run_many, run_paths
from wag.experiments.seeding import config_hash, filter_rng, parse_seeds, scenario_rng
from wag.experiments.table import (
    aggregate,
    format_results,
    load_summaries,
    results_text,
    run_metrics,
)

__all__ = [
    "DEFAULTS",
    "EXPERIMENTS",
    "PAPER_CHICAGO",
    "PAPER_SINGAPORE",
    "STEP_COLUMNS",
    "SYSTEMS",
    "RunData",
    "RunInputs",
    "aggregate",
    "config_hash",
    "filter_rng",
    "format_results",
    "load_run",
    "load_steps",
    "load_summaries",
    "localize",
    "make_config",
    "paper_value",
    "parse_seeds",
    "results_text",
    "run_experiment",
    "run_many",
    "run_metrics",
    "run_paths",
    "scenario_rng",
]
