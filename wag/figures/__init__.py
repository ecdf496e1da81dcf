"""Matplotlib figures that reproduce the paper's figures, one ``fig_<name>`` function per figure,
and the tables in Markdown: results in, figures and tables out. Nothing here runs, trains,
embeds or renders (the studies in :mod:`wag.studies` do), and importing the package is light.

Each function takes plain arrays or tables (no file I/O, nothing heavy) and an optional ``ax`` /
``axes``, and returns a :class:`matplotlib.figure.Figure`; the paper's figure label is in the
name (``fig_base_meas_model`` is the paper's Fig. base_meas_model). ``wag figures -o DIR``
(:mod:`wag.cli.figures_groups`) runs the studies and writes every figure as PNG; the notebooks
under ``notebooks/`` call the same functions.

Modules: :mod:`~wag.figures.style` (look, PNG writing), :mod:`~wag.figures.compute` (Figs.
storage, computation, the cost table), :mod:`~wag.figures.measurement` (Figs. base_meas_model,
our_meas_model, goodness of fit, the fit table), :mod:`~wag.figures.sensitivity` (Fig.
sensitivity: sigma and beta sweeps), :mod:`~wag.figures.runs` (Figs. path, bam, err_conv,
mse_conv, exp_pf, vig_conv, sing_path), :mod:`~wag.figures.cities` (all of those from the
studies' views of the runs), :mod:`~wag.figures.filters` (Fig. pf_grid and its table),
:mod:`~wag.figures.retrieval` (loss-ablation table and top-5 pictures), :mod:`~wag.figures.offsets`,
:mod:`~wag.figures.scale`, :mod:`~wag.figures.frontier`, :mod:`~wag.figures.tables` (Tables
summary_results, sing_acc; Markdown and CSV writing) and :mod:`~wag.figures.notebooks` (running
the notebooks headless).
"""

from typing import TYPE_CHECKING

from wag._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: PEP 562)
_EXPORTS = {
    "fig_computation": "wag.figures.compute",
    "fig_storage": "wag.figures.compute",
    "fig_base_meas_model": "wag.figures.measurement",
    "fig_meas_goodness_of_fit": "wag.figures.measurement",
    "fig_our_meas_model": "wag.figures.measurement",
    "fig_retrieval_examples": "wag.figures.retrieval",
    "fig_bam": "wag.figures.runs",
    "fig_err_conv": "wag.figures.runs",
    "fig_err_paths": "wag.figures.runs",
    "fig_exp_pf": "wag.figures.runs",
    "fig_mse_conv": "wag.figures.runs",
    "fig_path": "wag.figures.runs",
    "fig_sing_path": "wag.figures.runs",
    "fig_vig_conv": "wag.figures.runs",
    "fig_sensitivity": "wag.figures.sensitivity",
    "save_png": "wag.figures.style",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # what static tools see
    from wag.figures.compute import fig_computation, fig_storage
    from wag.figures.measurement import (
        fig_base_meas_model,
        fig_meas_goodness_of_fit,
        fig_our_meas_model,
    )
    from wag.figures.retrieval import fig_retrieval_examples
    from wag.figures.runs import (
        fig_bam,
        fig_err_conv,
        fig_err_paths,
        fig_exp_pf,
        fig_mse_conv,
        fig_path,
        fig_sing_path,
        fig_vig_conv,
    )
    from wag.figures.sensitivity import fig_sensitivity
    from wag.figures.style import save_png
