"""Reading runs back from ``runs/``: one run's table, summary and particle clouds, or the
per-step tables of many runs in one long frame (for figures and notebooks).

    >>> from wag.experiments.results import load_run, load_steps
    >>> run = load_run("runs", "chicago-c1", "wag", 0)
    >>> run.steps["error_m"], run.summary["metrics"]["final_error_m"], run.clouds["last_xy"]
    >>> df = load_steps("runs", experiments=["chicago-c1"], systems=["wag", "baseline"])
    >>> df.groupby(["system", "step"])["rms_to_truth_m"].median()
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wag.experiments.runfiles import run_paths

_STEM = re.compile(r"^(?P<system>.+)-seed(?P<seed>\d+)$")


@dataclass
class RunData:
    """One run read back.

    Attributes:
        steps: the per-step table (:data:`wag.experiments.loop.STEP_COLUMNS`).
        summary: the summary JSON (``metrics``, ``config``, ``provenance``, ``timings_s``, ...).
        clouds: ``first_xy``/``last_xy`` ``(n, 2)`` float32 metres and ``first_log_weights``/
            ``last_log_weights`` ``(n,)`` of a uniform subsample of the first and last clouds.
        rrd: path of the Rerun recording, or ``None`` when the run was made without it.
    """

    steps: pd.DataFrame
    summary: dict[str, Any]
    clouds: dict[str, np.ndarray]
    rrd: Path | None


def load_run(
    runs_dir: str | Path, experiment: str, system: str, seed: int, world_seed: int = 0
) -> RunData:
    """Read one run; a missing run raises :class:`FileNotFoundError` with the command making it."""
    paths = run_paths(runs_dir, experiment, system, seed, world_seed)
    if not paths["summary"].exists():
        worlds = f" --world-seeds {world_seed}" if world_seed else ""
        raise FileNotFoundError(
            f"no run {paths['summary']}; make it with "
            f"`wag run {experiment} --system {system} --seeds {seed}{worlds} --runs-dir {runs_dir}`"
        )
    with np.load(paths["clouds"]) as z:
        clouds = {k: z[k] for k in z.files}
    return RunData(
        steps=pd.read_parquet(paths["table"]),
        summary=json.loads(paths["summary"].read_text()),
        clouds=clouds,
        rrd=paths["rrd"] if paths["rrd"].exists() else None,
    )


def load_steps(
    runs_dir: str | Path,
    experiments: Iterable[str] | None = None,
    systems: Iterable[str] | None = None,
    seeds: Iterable[int] | None = None,
) -> pd.DataFrame:
    """Every per-step table under ``runs_dir`` (filtered), concatenated with ``experiment``,
    ``system`` and ``seed`` columns in front."""
    want_e = set(experiments) if experiments else None
    want_s = set(systems) if systems else None
    want_k = {int(k) for k in seeds} if seeds is not None else None
    frames = []
    for path in sorted(Path(runs_dir).glob("*/*-seed*.parquet")):
        m = _STEM.match(path.stem)
        exp = path.parent.name
        if m is None or (want_e and exp not in want_e) or (want_s and m["system"] not in want_s):
            continue
        seed = int(m["seed"])
        if want_k is not None and seed not in want_k:
            continue
        df = pd.read_parquet(path)
        df.insert(0, "seed", seed)
        df.insert(0, "system", m["system"])
        df.insert(0, "experiment", exp)
        frames.append(df)
    if not frames:
        return pd.DataFrame(columns=["experiment", "system", "seed"])
    return pd.concat(frames, ignore_index=True)
