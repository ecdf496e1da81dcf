"""Run metrics and the results table next to the paper's (Table summary_results, Table sing_acc).

:func:`run_metrics` reduces one run's per-step table to the paper's three numbers; the rest reads
the runs' JSON summaries back from ``runs/`` and reports the median and range over seeds.

The table hides nothing: a summary that cannot be read is said
(:func:`wag.experiments.summaries.load_summaries`'s ``warn``, one line per file naming the run to
redo), and runs of one (experiment, system) made with different settings
(:func:`wag.experiments.summaries.pool_key`: the configuration and the inputs' identity, all but
the world seed) are never pooled: they are separate rows, numbered, with the settings that
differ in a note under the table.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wag.experiments.summaries import (  # noqa: F401 - read back here, re-exported
    METRICS,
    SummaryWarning,
    load_summaries,
    pool_key,
    variant_notes,
)
from wag.filter.steps import precision_metrics
from wag.system.presets import EXPERIMENTS, PAPER_CHICAGO, PAPER_CITATION, SYSTEMS, paper_value

METRIC_LABELS = {
    "average_error_m": "average error (m)",
    "final_error_m": "final error (m)",
    "convergence_step": "convergence (steps)",
}


def run_steps(summary_path: str | Path) -> pd.DataFrame:
    """The per-step table of a run, from its summary's path (``<system>-seed<k>.json`` ->
    ``.parquet``)."""
    return pd.read_parquet(Path(summary_path).with_suffix(".parquet"))


def run_precision(steps: pd.DataFrame, threshold_m: float) -> dict[str, Any]:
    """One run's :func:`precision_metrics` (its convergence step from ``threshold_m``), with its
    final error, the share of steps the fine stage measured, the fine stage's median seconds a
    step when on (NaN if never) and the median similarity seconds a step."""
    from wag.filter.metrics import convergence_step

    conv = convergence_step(steps["rms_to_truth_m"].to_numpy(), float(threshold_m))
    on = steps["fine_on"].to_numpy(bool) if "fine_on" in steps else np.zeros(0, bool)
    return {
        **precision_metrics(steps, conv),
        "final_error_m": float(steps["error_m"].iloc[-1]),
        "fine_share": float(on.mean()) if on.size else 0.0,
        "t_fine_s": float(steps["t_fine_s"][on].median()) if on.any() else np.nan,
        "t_similarity_s": float(steps["t_similarity_s"].median()),
    }


def precision_rows(
    runs_dir: str | Path,
    experiments: Iterable[str] | None = None,
    systems: Iterable[str] | None = None,
    warn: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """Per (experiment, system) and settings (``variant``, numbered as :func:`aggregate` numbers
    them): the runs, how many converged, and the medians over runs of the final error, of
    :func:`precision_metrics` and of the fine stage's seconds per step when on, recomputed from
    each run's per-step table (so runs written before these metrics count too).
    """
    df = load_summaries(runs_dir, experiments, warn)
    if systems is not None:
        df = df[df["system"].isin(list(systems))]
    out = []
    keys_of = {
        name: list(dict.fromkeys(g["config_key"]))
        for name, g in df.groupby(["experiment", "system"], sort=False)
    }
    for (exp, sysname, key), g in df.groupby(["experiment", "system", "config_key"], sort=False):
        r = pd.DataFrame(
            [
                run_precision(run_steps(p), t)
                for p, t in zip(g["path"], g["threshold_m"], strict=True)
            ]
        )
        post = pd.to_numeric(r["post_convergence_error_m"], errors="coerce")
        keys = keys_of[(exp, sysname)]
        variant = keys.index(key) + 1 if len(keys) > 1 else 0
        out.append(
            {
                "experiment": exp,
                "system": sysname,
                "variant": variant,
                "n_runs": len(g),
                "n_worlds": int(g["world_seed"].nunique()),
                "n_converged": int(post.notna().sum()),
                "final_error_m": float(r["final_error_m"].median()),
                "final_error_q90_m": float(r["final_error_m"].quantile(0.9)),
                "post_convergence_error_m": float(post.median()),
                "odometry_step_error_m": float(r["odometry_step_error_m"].median()),
                "fine_share": float(r["fine_share"].median()),
                "t_fine_ms": 1e3 * float(r["t_fine_s"].median()),
            }
        )
    return _in_preset_order(pd.DataFrame(out))


def format_precision(rows: pd.DataFrame) -> str:
    """:func:`precision_rows` as text."""
    if rows.empty:
        return "no runs found\n"
    lines = [
        f"{'experiment':<12} {'system':<14} {'runs':>4} {'conv.':>6} {'final (m)':>9} "
        f"{'q90':>6} {'after conv. (m)':>15} {'odometry (m)':>12} {'fine on':>7} {'fine ms':>7}"
    ]
    for _, r in rows.iterrows():
        lines.append(
            f"{r['experiment']:<12} {_label(r):<14} {r['n_runs']:>4d} "
            f"{r['n_converged']:>3d}/{r['n_runs']:<2d} {r['final_error_m']:>9.1f} "
            f"{r['final_error_q90_m']:>6.1f} {r['post_convergence_error_m']:>15.1f} "
            f"{r['odometry_step_error_m']:>12.1f} {r['fine_share']:>7.0%} "
            + ("      -" if np.isnan(r["t_fine_ms"]) else f"{r['t_fine_ms']:>7.0f}")
        )
    lines += [
        "",
        "medians over runs. final: the last step's error (q90: its 90th percentile over runs);",
        "after conv.: each run's median error from its convergence step on; odometry: the median",
        "error of one step's odometry (the noise a prediction adds between two measurements);",
        "fine on: the share of steps the coarse-to-fine stage measured; fine ms: its time a step.",
    ]
    return "\n".join(lines) + "\n"


def aggregate(df: pd.DataFrame) -> pd.DataFrame:
    """Median, min and max over runs (filter seeds, and world seeds when runs of several worlds
    are there) of each metric, per (experiment, system).

    A run that did not converge counts as ``+inf`` in the convergence step, so the median is
    ``inf`` (shown as "-") when half the seeds or more did not converge.

    Runs with different :func:`pool_key` (``config_key``) are never pooled: each set is a row of
    its own, ``variant`` 1, 2, ... (0 when an (experiment, system) has one set) with ``settings``,
    what differs (:func:`variant_notes`).
    """
    df = df.copy()
    if "config_key" not in df:
        df["config_key"] = ""
    out = []
    for (exp, sysname), gs in df.groupby(["experiment", "system"], sort=False):
        keys = list(dict.fromkeys(gs["config_key"]))
        notes = [""] * len(keys)
        if len(keys) > 1:
            first = [
                gs.loc[gs["config_key"] == k, "path"].iloc[0] if "path" in gs else None
                for k in keys
            ]
            notes = variant_notes(first, keys)
        for v, (key, note) in enumerate(zip(keys, notes, strict=True), start=1):
            g = gs[gs["config_key"] == key]
            row = _aggregate_rows(exp, sysname, g)
            row.update(variant=v if len(keys) > 1 else 0, settings=note, config_key=key)
            out.append(row)
    return _in_preset_order(pd.DataFrame(out))


def _aggregate_rows(exp: str, sysname: str, g: pd.DataFrame) -> dict[str, Any]:
    """One row of :func:`aggregate`: the medians and ranges of ``g``'s runs."""
    row: dict[str, Any] = {
        "experiment": exp,
        "system": sysname,
        "n_seeds": len(g),
        "n_worlds": int(g["world_seed"].nunique()) if "world_seed" in g else 1,
        "n_converged": int(g["converged"].astype(bool).sum()),
    }
    for m in METRICS:
        v = pd.to_numeric(g[m], errors="coerce").to_numpy(dtype=np.float64)
        if m == "convergence_step":
            v = np.where(np.isnan(v), np.inf, v)
        row[f"{m}_median"] = float(np.median(v))
        row[f"{m}_min"] = float(np.min(v))
        row[f"{m}_max"] = float(np.max(v))
    if "route_median_rank" in g:  # the true tile's rank along the route (diagnostic)
        r = pd.to_numeric(g["route_median_rank"], errors="coerce").to_numpy(dtype=np.float64)
        row["route_median_rank_median"] = float(np.median(r)) if np.isfinite(r).any() else None
    return row


def _in_preset_order(res: pd.DataFrame) -> pd.DataFrame:
    """Rows sorted by experiment, then system, in the presets' order (unknown names last)."""
    if res.empty:
        return res
    exp_order = {e: i for i, e in enumerate(EXPERIMENTS)}
    sys_order = {s: i for i, s in enumerate(SYSTEMS)}
    res["_e"] = res["experiment"].map(lambda e: exp_order.get(e, 99))
    res["_s"] = res["system"].map(lambda s: sys_order.get(s, 99))
    order = ["_e", "_s", *(["variant"] if "variant" in res else [])]
    return res.sort_values(order, kind="stable").drop(columns=["_e", "_s"]).reset_index(drop=True)


def _num(v: Any, metric: str) -> str:
    if v is None or (isinstance(v, float) and math.isinf(v)):
        return "-"
    if isinstance(v, str):
        return v
    if metric == "convergence_step":
        return f"{v:.0f}"
    return f"{v:.1f}" if abs(v) < 100 else f"{v:.0f}"


def _label(r: Any) -> str:
    """A row's system, numbered ``wag [2]`` when its runs come in several settings."""
    v = r.get("variant") if hasattr(r, "get") else None
    return f"{r['system']} [{int(v)}]" if v else str(r["system"])


def _paper(experiment: str, system: str, metric: str) -> str:
    p = paper_value(experiment, system, metric)
    if p is None:
        return "n/a"
    if isinstance(p, str):
        return p
    return f"{p:g}" + (" CVM-Net" if experiment == "singapore" and system == "baseline" else "")


def _paper_systems(experiment: str) -> list[str]:
    if experiment == "singapore":
        return ["baseline", "wag"]
    return list(PAPER_CHICAGO.get(experiment, {}))


#: The width of a metric's column in :func:`format_results`.
_WIDTH = 34


def format_results(agg: pd.DataFrame) -> str:
    """A plain-text table: ours (median [min-max] over seeds) next to the paper's number, with a
    row for every system the paper reports on each experiment shown (``not run`` when we have
    no run of it)."""
    if agg.empty:
        return "no runs found (run e.g. `wag run chicago-c1 --system wag --seeds 0-9` first)\n"
    rows: dict[tuple[str, str], list] = {}
    for _, r in agg.iterrows():
        rows.setdefault((r["experiment"], r["system"]), []).append(r)
    sw = max([13, *(len(_label(r)) for rs in rows.values() for r in rs)])
    lines = _header(sw)
    notes = []
    for exp in dict.fromkeys(agg["experiment"]):
        systems = list(
            dict.fromkeys([*agg.loc[agg["experiment"] == exp, "system"], *_paper_systems(exp)])
        )
        systems.sort(key=lambda s: list(SYSTEMS).index(s) if s in SYSTEMS else 99)
        for system in systems:
            for r in rows.get((exp, system), [None]):
                lines.append(_row(exp, system, r, sw))
                if r is not None and r.get("variant"):
                    notes.append(f"  {exp} {_label(r)}: {r['settings']}")
    worlds = sorted(set(int(v) for v in agg.get("n_worlds", [1])))
    return "\n".join(lines + _footer(notes, worlds)) + "\n"


def _header(sw: int) -> list[str]:
    """The table's two header lines and its rule (``sw``: the system column's width)."""
    header = f"{'experiment':<12} {'system':<{sw}} {'seeds':>5} {'conv.':>6}"
    for m in METRICS:
        header += f"  {METRIC_LABELS[m]:<{_WIDTH}}"
    sub = f"{'':<12} {'':<{sw}} {'':>5} {'':>6}" + "".join(
        f"  {'ours median [min, max] | paper':<{_WIDTH}}" for _ in METRICS
    )
    return [header.rstrip(), sub.rstrip(), "-" * len(header.rstrip())]


def _row(exp: str, system: str, r: Any, sw: int) -> str:
    """One row: an aggregated row ``r`` of ``system`` on ``exp``, or ``None`` (not run), each
    metric beside the paper's."""
    if r is None:
        line = f"{exp:<12} {system:<{sw}} {0:>5d} {'':>6}"
    else:
        line = (
            f"{exp:<12} {_label(r):<{sw}} {r['n_seeds']:>5d} "
            f"{r['n_converged']:>3d}/{r['n_seeds']:<2d}"
        )
    for m in METRICS:
        if r is None:
            ours = "not run"
        else:
            ours = (
                f"{_num(r[f'{m}_median'], m)} [{_num(r[f'{m}_min'], m)}, {_num(r[f'{m}_max'], m)}]"
            )
        line += f"  {ours + ' | ' + _paper(exp, system, m):<{_WIDTH}}"
    return line.rstrip()


def _footer(notes: list[str], worlds: list[int]) -> list[str]:
    """The lines under the table: the settings of the rows not pooled, the world seeds, and
    what the columns mean and where the paper's numbers come from."""
    lines = []
    if notes:
        lines += [
            "",
            "runs made with different settings are not pooled (rerun the stale ones with "
            "--overwrite, or delete them):",
            *notes,
        ]
    lines += [
        "",
        *(
            [
                f"runs over {'/'.join(map(str, worlds))} unseen world seeds of the preset "
                "(--world-seeds)"
            ]
            if worlds != [1]
            else []
        ),
        "ours: median [min, max] over seeds. "
        "conv.: seeds whose RMS particle distance to the truth ends within",
        "one tile and stays there; "
        "the convergence step is the first such step (0-based, = odometry updates",
        "before it), '-' when half the seeds or more never converge.",
        f"paper: {PAPER_CITATION},",
        "Table summary_results (Chicago C-1..C-3), "
        "Table sing_acc (Singapore; its baseline is CVM-Net),",
        "Section 'Trinomial loss ablation' (no-trinomial on C-1). "
        "n/a = not reported; '-' = did not converge.",
    ]
    return lines


def results_text(
    runs_dir: str | Path,
    experiments: Iterable[str] | None = None,
    warn: Callable[[str], None] | None = None,
) -> str:
    """Read every summary under ``runs_dir`` and format the results table (``warn`` as in
    :func:`load_summaries`)."""
    return format_results(aggregate(load_summaries(runs_dir, experiments, warn)))
