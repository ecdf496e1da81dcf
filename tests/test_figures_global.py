"""``wag figures --only global``: Table global from the global-localisation runs (quick mode),
its cells checked against the runs' own per-step tables, recomputed here by hand."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from wag.figures.tables import global_frame


def _converged_from(rms: np.ndarray, threshold: float) -> int | None:
    """The first step from which ``rms`` stays below ``threshold`` (None: never)."""
    below = rms <= threshold
    for t in range(len(rms)):
        if below[t:].all():
            return t
    return None


def test_quick_global_table_holds_the_runs_numbers(tmp_path) -> None:
    from wag.cli import main
    from wag.studies.global_localisation import GLOBAL_SYSTEMS, QUICK_EXPERIMENTS

    assert main(["figures", "-o", str(tmp_path), "--quick", "--only", "global"]) == 0
    table = pd.read_csv(tmp_path / "table_global.csv", dtype=str)
    md = (tmp_path / "table_global.md").read_text()
    assert md.startswith("| path | system | converged |") and "Global localisation" in md
    assert list(table["path"]) == [e for e in QUICK_EXPERIMENTS for _ in GLOBAL_SYSTEMS]
    assert len(table) == len(GLOBAL_SYSTEMS)
    for (_, row), system in zip(table.iterrows(), GLOBAL_SYSTEMS, strict=True):
        summary = tmp_path / "runs" / row["path"] / f"{system}-seed0.json"
        meta = json.loads(summary.read_text())
        assert meta["init"]["kind"] == "uniform" and meta["config"]["n_particles"] == 2000
        steps = pd.read_parquet(summary.with_suffix(".parquet"))
        final = float(steps["error_m"].iloc[-1])  # one run: the median is its final error
        assert row["final error (m)"] == (f"{final:.1f}" if final < 100 else f"{final:.0f}")
        mean = float(steps["error_m"].mean())
        assert row["average error (m)"] == (f"{mean:.1f}" if mean < 100 else f"{mean:.0f}")
        conv = _converged_from(steps["rms_to_truth_m"].to_numpy(), 60.0)
        assert row["converged"] == f"{int(conv is not None)}/1"
        assert row["convergence (steps)"] == ("-" if conv is None else str(conv))
    assert not list((tmp_path / "runs").rglob("*.rrd"))  # no Rerun recordings


def test_global_frame_reports_median_and_range_over_runs() -> None:
    agg = pd.DataFrame(
        [
            {
                "experiment": "chicago-c2-global",
                "system": "wag-grid",
                "variant": 0,
                "n_seeds": 10,
                "n_converged": 9,
                "average_error_m_median": 51.74,
                "average_error_m_min": 20.0,
                "average_error_m_max": 130.0,
                "final_error_m_median": 12.25,
                "final_error_m_min": 1.04,
                "final_error_m_max": 30.0,
                "convergence_step_median": 11.0,
                "convergence_step_min": 7.0,
                "convergence_step_max": np.inf,
            }
        ]
    )
    row = global_frame(agg).iloc[0].to_dict()
    assert row == {
        "path": "chicago-c2-global",
        "system": "WAG, grid filter",
        "converged": "9/10",
        "average error (m)": "52 [20-130]",
        "final error (m)": "12.2 [1.0-30.0]",
        "convergence (steps)": "11 [7-never]",
    }
