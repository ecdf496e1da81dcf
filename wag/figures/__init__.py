"""Matplotlib figures that reproduce the paper's figures, one ``fig_<name>`` function per figure.

Each function takes plain arrays or tables (no file I/O, nothing heavy) and an optional ``ax`` /
``axes``, and returns a :class:`matplotlib.figure.Figure`; the paper's figure label is in the
name (``fig_base_meas_model`` is the paper's Fig. base_meas_model). :mod:`wag.figures.build`
gathers the data from the project's own runs and writes every figure as PNG
(``wag figures -o DIR``); the notebooks under ``notebooks/`` call the same functions.
"""

from wag.figures.compute import fig_computation, fig_storage
from wag.figures.measurement import fig_base_meas_model, fig_meas_goodness_of_fit, fig_our_meas_model
from wag.figures.style import save_png

__all__ = [
    "fig_base_meas_model",
    "fig_computation",
    "fig_meas_goodness_of_fit",
    "fig_our_meas_model",
    "fig_storage",
    "save_png",
]
