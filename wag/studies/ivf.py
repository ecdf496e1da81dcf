"""The approximate ``max(s)`` on real embeddings (notebook 05, the scale extra): the system
``wag-ivf`` (an inverted-file index for the best tile, :class:`wag.tiles.maxsearch.MaxIndex`)
against the exact ``wag`` on the same seeds, and what it costs their results."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wag.config import merge
from wag.studies import Noted

#: The systems the approximate-maximum study compares (:func:`ivf_table`).
IVF_SYSTEMS = ("wag", "wag-ivf")
#: The worlds and seeds of the approximate-maximum study's full mode (notebook 05).
IVF_WORLDS, IVF_SEEDS = (0, 1, 2, 3, 4), (0, 1, 2)


def ivf_table(runs_dir: Any, experiment: str, systems: Sequence[str] = IVF_SYSTEMS) -> Any:
    """Per system, over its runs of ``experiment`` under ``runs_dir``: runs, converged, median
    final error, convergence step and error after convergence, and (from the per-step tables'
    ``max_gap``) the share of steps whose approximate ``max(s)`` fell short and the largest gap.
    What the exact ``wag`` and the approximate ``wag-ivf`` cost each other on the same seeds."""
    from wag.experiments.table import load_summaries, run_precision, run_steps
    from wag.filter.metrics import convergence_step

    df = load_summaries(runs_dir, [experiment])
    out = []
    for name in systems:
        g = df[df["system"] == name]
        if g.empty:
            continue
        steps = [run_steps(p) for p in g["path"]]
        ths = list(g["threshold_m"])
        prec = [run_precision(t, th) for t, th in zip(steps, ths, strict=True)]
        conv = pd.Series(
            [convergence_step(t["rms_to_truth_m"].to_numpy(), th) for t, th in zip(steps, ths)],
            dtype=float,
        )
        post = pd.to_numeric(pd.Series([p["post_convergence_error_m"] for p in prec]))
        gaps = np.concatenate(  # runs written before the column: an exact maximum
            [t["max_gap"].to_numpy(float) if "max_gap" in t else np.zeros(len(t)) for t in steps]
        )
        out.append(
            {
                "system": name,
                "runs": len(g),
                "converged": int(conv.notna().sum()),
                "final_error_m": float(np.median([p["final_error_m"] for p in prec])),
                "convergence_step": float(conv.median()),
                "after_convergence_m": float(post.median()),
                "steps_max_short_pct": 100.0 * float(np.mean(gaps > 0)),
                "largest_gap": float(gaps.max()),
            }
        )
    return pd.DataFrame(out)


def ivf_result(quick: bool, runs_dir: Path, progress: bool = True) -> tuple[Any, str]:
    """The approximate ``max(s)`` against the exact one on the same seeds (:func:`ivf_table`)
    and a note. Quick mode: synthetic Singapore with the shipped networks (256 tiles, a
    16-cluster index), 3 seeds of 2,000 particles; full mode: C-1 in :data:`IVF_WORLDS` x
    :data:`IVF_SEEDS`, made where missing."""
    from wag.experiments.runner import run_many

    if quick:  # Singapore: 256 tiles, a 16-cluster index
        experiment, runs, seeds = "singapore", Path(runs_dir) / "ivf", [0, 1, 2]
        overrides: Any = {"n_particles": 2000}
        note = (
            "Quick mode: synthetic Singapore (256 tiles), 2,000 particles, 3 seeds; full mode runs "
            "C-1 in five unseen worlds."
        )
    else:
        experiment, runs, seeds = "chicago-c1", Path(runs_dir), list(IVF_SEEDS)
        overrides = [{"world": {"seed": w}} for w in IVF_WORLDS]
        note = (
            f"Full mode: C-1 in unseen worlds {', '.join(map(str, IVF_WORLDS))}, filter seeds "
            f"{', '.join(map(str, IVF_SEEDS))}, 100,000 particles from the paper's prior."
        )
    run_many(
        [experiment],
        list(IVF_SYSTEMS),
        seeds,
        runs,
        overrides,
        rerun=False,
        progress=progress,
        log=None,
    )
    return ivf_table(runs, experiment), note


#: :func:`run`'s settings: quick mode, the runs folder, progress bars.
DEFAULT_CONF: dict[str, Any] = {"quick": False, "runs_dir": "runs", "progress": True}


def run(conf: Mapping[str, Any] | None = None) -> Noted:
    """:func:`ivf_result` with ``conf`` merged over :data:`DEFAULT_CONF`."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.ivf.run")
    return Noted(*ivf_result(c["quick"], Path(c["runs_dir"]), c["progress"]))
