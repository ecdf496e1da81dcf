"""The measurement models' data (notebook 02): validation pair statistics per network, on the
validation worlds the experiments fit their models on.

:mod:`wag.figures.measurement` draws Figs. base_meas_model, our_meas_model and the goodness of
fit from them (``measurement_figures``) and makes the fit table (``measurement_fit_frame``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from wag.config import merge

#: Validation pairs per kind (positive, semi-positive), by quick mode.
MEASUREMENT_PAIRS = {True: 60, False: 300}


def measurement_pairs(quick: bool, checkpoints: dict[str, str] | None = None) -> dict[str, dict]:
    """Validation pair statistics per network
    (``{"baseline": checkpoint, "trinomial": checkpoint}``, the shipped ones by default), on the
    validation worlds the experiments fit their models on
    (:func:`wag.system.fits.fit_worlds` of each network; never an experiment world).

    The same as :func:`wag.system.fits.validation_pairs` for each network (same queries for the
    same worlds, so the same fits as the experiments' ``measurement_fit``), with the query
    panoramas rendered once for all networks. Values: ``{"xy", "kind", "sim_true", "sim_max",
    "z", "dist_true", "rank", "world"}`` arrays.
    """
    from wag.nn.checkpoint import checkpoint_for
    from wag.system.fits import fit_worlds, validation_pairs

    checkpoints = checkpoints or {"baseline": "baseline", "trinomial": "trinomial"}
    out: dict[str, dict] = {}
    rendered: dict = {}
    for net, ckpt in checkpoints.items():
        model = checkpoint_for(ckpt)[0]
        out[net] = validation_pairs(
            model, fit_worlds(ckpt), MEASUREMENT_PAIRS[quick], not quick, queries=rendered
        )
    return out


#: :func:`run`'s settings: quick mode and the networks (``None``: the shipped baseline and
#: trinomial networks).
DEFAULT_CONF: dict[str, Any] = {"quick": False, "checkpoints": None}


def run(conf: Mapping[str, Any] | None = None) -> dict[str, dict]:
    """:func:`measurement_pairs` with ``conf`` merged over :data:`DEFAULT_CONF`."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.measurement.run")
    return measurement_pairs(c["quick"], c["checkpoints"])
