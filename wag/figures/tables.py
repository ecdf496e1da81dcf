"""Tables summary_results and sing_acc in the paper's layout, ours beside the paper's number.

Input: :func:`wag.experiments.table.aggregate` (median, min and max over seeds per experiment and
system). Cells read ``median [min-max] (n seeds)``; a convergence step is ``-`` when the median
run never converged (as the paper writes it), and ``k/n converged`` says how many seeds did.

:func:`markdown_table` and :func:`write_table` write any table as Markdown (with its note) and CSV.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from wag.experiments.table import METRIC_LABELS, METRICS
from wag.io import write_text
from wag.system.presets import PAPER_SINGAPORE, paper_value

SYSTEM_NAMES = {
    "baseline": "Baseline",
    "wag": "WAG",
    "no-trinomial": "WAG without trinomial",
    "odometry": "Dead reckoning (odometry alone, the floor)",
    "wag-fine": "WAG + fine stage (coarse-to-fine, ours)",
    "wag-grid": "WAG, grid filter",
    "baseline-grid": "Baseline, grid filter",
}


def _fmt(v: float | None) -> str:
    """Ours: one decimal under 100 m, none above; ``-`` for never / not a number."""
    if v is None or (isinstance(v, float) and (math.isinf(v) or math.isnan(v))):
        return "-"
    return f"{v:.1f}" if abs(v) < 100 else f"{v:.0f}"


def _fmt_paper(v: float) -> str:
    """The paper's number as printed (``21``, ``16.39``)."""
    return f"{float(v):g}"


def _ours(row: pd.Series, metric: str, counts: bool = True) -> str:
    """One cell: ``median [min-max]`` over the runs; a convergence step says ``(k/n converged)``
    unless ``counts`` is false."""
    med, lo, hi = row[f"{metric}_median"], row[f"{metric}_min"], row[f"{metric}_max"]
    n = int(row["n_seeds"])
    if metric == "convergence_step":  # whole steps; a seed that never converged counts as +inf

        def step(v: float, never: str) -> str:
            return never if math.isinf(v) or math.isnan(v) else f"{v:.0f}"

        conv = int(row["n_converged"])
        text = (
            step(med, "-")
            if n == 1 or conv == 0
            else f"{step(med, '-')} [{step(lo, 'never')}-{step(hi, 'never')}]"
        )
        return text + (f" ({conv}/{n} converged)" if counts else "")
    finite = [abs(v) for v in (med, lo, hi) if v is not None and math.isfinite(v)]
    digits = 0 if finite and max(finite) >= 100 else 1  # one precision per cell

    def num(v: float) -> str:
        return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"

    return num(med) if n == 1 else f"{num(med)} [{num(lo)}-{num(hi)}]"


def _paper(experiment: str, system: str, metric: str) -> str:
    p = paper_value(experiment, system, metric)
    return "n/a" if p is None else (p if isinstance(p, str) else _fmt_paper(p))


def summary_results_frame(
    agg: pd.DataFrame,
    experiments: tuple[str, ...] = ("chicago-c1", "chicago-c2", "chicago-c3"),
    systems: tuple[str, ...] = ("baseline", "wag", "no-trinomial", "odometry"),
) -> pd.DataFrame:
    """Table summary_results: one row per (metric, system), per experiment an "ours" and a "paper"
    column.

    Systems with no run under any of ``experiments`` are left out; missing cells read ``not run``.
    """
    have = agg[agg["experiment"].isin(experiments)]
    rows = []
    for metric in METRICS:
        for system in systems:
            if system not in set(have["system"]):
                continue
            row = {"metric": METRIC_LABELS[metric], "system": SYSTEM_NAMES.get(system, system)}
            for exp in experiments:
                hit = have[(have["experiment"] == exp) & (have["system"] == system)]
                row[f"{exp} ours"] = _ours(hit.iloc[0], metric) if len(hit) else "not run"
                row[f"{exp} paper"] = _paper(exp, system, metric)
            rows.append(row)
    return pd.DataFrame(rows)


def global_frame(
    agg: pd.DataFrame,
    experiments: tuple[str, ...] = ("chicago-c1-global", "chicago-c2-global", "chicago-c3-global"),
    systems: tuple[str, ...] = ("wag", "baseline", "wag-grid", "baseline-grid"),
) -> pd.DataFrame:
    """Table global: one row per (path, system) of ``agg`` (:func:`aggregate`): the runs that
    converged (``k/n``), then the average and final errors and the convergence step, each
    ``median [min-max]`` over the runs as in Table summary_results. Pairs with no run are left
    out; runs of one pair made with different settings are rows of their own, ``[1]``, ``[2]``."""
    rows = []
    for exp in experiments:
        for system in systems:
            hit = agg[(agg["experiment"] == exp) & (agg["system"] == system)]
            for _, r in hit.iterrows():  # runs of other settings: rows of their own, numbered
                variant = int(r.get("variant") or 0)
                row = {
                    "path": exp,
                    "system": SYSTEM_NAMES.get(system, system)
                    + (f" [{variant}]" if variant else ""),
                    "converged": f"{int(r['n_converged'])}/{int(r['n_seeds'])}",
                }
                for metric in METRICS:
                    row[METRIC_LABELS[metric]] = _ours(r, metric, counts=False)
                rows.append(row)
    return pd.DataFrame(rows)


#: Table fov's systems (issue 28), in its order, and what each one sees.
FOV_SYSTEM_NAMES = {
    "rewag": "ReWAG-style (pose-aware, unknown heading)",
    "rewag-compass": "ReWAG-style + compass (10 deg)",
    "rewag-fine": "ReWAG-style + coarse-to-fine stage",
    "rewag-linear": "ReWAG-style, headings interpolated between bins",
    "rewag-cross": "ReWAG-style, cross-style network (60-100 deg, chicago unseen)",
    "fov-agnostic": "FOV-agnostic (panorama network on the camera)",
    "wag": "WAG, 360-degree panorama (upper bound)",
    "odometry": "odometry only (floor)",
}


def fov_frame(agg: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """Table fov: one row per (path and camera, system) of ``agg`` (:func:`aggregate` of the
    camera experiments' runs ``runs``): the runs that converged (``k/n``), the final error and
    the convergence step (``median [min-max]`` over the runs, as Table summary_results), and
    for a pose filter the final heading error and the heading error once converged (medians
    over the runs; over the converged runs for the latter)."""
    rows = []
    for _, r in agg.iterrows():
        if r["system"] not in FOV_SYSTEM_NAMES:
            continue
        variant = int(r.get("variant") or 0)
        mine = runs[(runs["experiment"] == r["experiment"]) & (runs["system"] == r["system"])]
        if "config_key" in runs and r.get("config_key"):
            mine = mine[mine["config_key"] == r["config_key"]]
        rows.append(
            {
                "path": r["experiment"],
                "system": FOV_SYSTEM_NAMES[r["system"]] + (f" [{variant}]" if variant else ""),
                "converged": f"{int(r['n_converged'])}/{int(r['n_seeds'])}",
                METRIC_LABELS["final_error_m"]: _ours(r, "final_error_m"),
                METRIC_LABELS["convergence_step"]: _ours(r, "convergence_step", counts=False),
                "final heading error (deg)": _median_cell(mine, "final_heading_error_deg"),
                "heading error once converged (deg)": _median_cell(
                    mine, "post_convergence_heading_error_deg"
                ),
            }
        )
    order = {name: k for k, name in enumerate(FOV_SYSTEM_NAMES.values())}
    frame = pd.DataFrame(rows)
    if frame.empty:
        return frame
    paths = {p: k for k, p in enumerate(dict.fromkeys(frame["path"]))}  # agg's preset order
    key = frame["system"].map(lambda s: order.get(s.split(" [")[0], 99))
    frame = frame.assign(_p=frame["path"].map(paths), _k=key)
    return frame.sort_values(["_p", "_k"], kind="stable").drop(columns=["_p", "_k"])


#: The kidnap table's systems, in order, and their names in it.
KIDNAP_SYSTEM_NAMES = {
    "wag-recover": "WAG with recovery",
    "wag": "WAG (no recovery)",
    "wag-grid-floor": "grid filter, mixing floor",
}


def kidnap_frame(runs: pd.DataFrame, target_steps: int) -> pd.DataFrame:
    """Table kidnap: per kidnap path and system (:data:`KIDNAP_SYSTEM_NAMES`), the runs back
    within one tile in at most ``target_steps`` after the kidnapping (``k/n``), the recovery
    steps of those that came back at all (``median [min-max]``), the error just after the jump
    and at the end (medians over the runs) and the particles injected (median)."""
    rows = []
    for (exp, system), g in runs.groupby(["experiment", "system"], sort=False):
        if system not in KIDNAP_SYSTEM_NAMES:
            continue
        rec = pd.to_numeric(g["recovery_steps"], errors="coerce")
        back = rec.dropna()
        rows.append(
            {
                "path": exp,
                "system": KIDNAP_SYSTEM_NAMES[system],
                f"back within {target_steps} steps": f"{int((back <= target_steps).sum())}/"
                f"{len(g)}",
                "recovery steps": _range_cell(back),
                "error after the jump (m)": _median_cell(g, "error_at_kidnap_m", 0),
                "final error (m)": _median_cell(g, "final_error_m"),
                "particles injected": _median_cell(g, "injected_total", 0),
            }
        )
    frame = pd.DataFrame(rows)
    if frame.empty:
        return frame
    order = {name: k for k, name in enumerate(KIDNAP_SYSTEM_NAMES.values())}
    frame = frame.assign(_k=frame["system"].map(order))
    return frame.sort_values(["path", "_k"], kind="stable").drop(columns="_k")


def kidnap_cost_frame(runs: pd.DataFrame) -> pd.DataFrame:
    """Table kidnap_cost: per ordinary Chicago path, WAG without and with recovery over the same
    runs: the median final error and convergence step of each and the changes (the final
    error's in per cent, the convergence step's in steps)."""
    rows = []
    for exp, g in runs.groupby("experiment", sort=True):
        plain, rec = g[g["system"] == "wag"], g[g["system"] == "wag-recover"]
        if plain.empty or rec.empty:
            continue
        f0, f1 = (float(np.median(x["final_error_m"])) for x in (plain, rec))
        c0, c1 = (_median_or_none(x["convergence_step"]) for x in (plain, rec))
        rows.append(
            {
                "path": exp,
                "runs": f"{len(plain)}, {len(rec)}",
                "final error (m), without": f"{f0:.1f}",
                "final error (m), with": f"{f1:.1f}",
                "change": f"{100 * (f1 - f0) / f0:+.1f} %",
                "convergence step, without": "-" if c0 is None else f"{c0:g}",
                "convergence step, with": "-" if c1 is None else f"{c1:g}",
                "change (steps)": "-" if c0 is None or c1 is None else f"{c1 - c0:+g}",
                "converged, without": f"{int(plain['converged'].sum())}/{len(plain)}",
                "converged, with": f"{int(rec['converged'].sum())}/{len(rec)}",
            }
        )
    return pd.DataFrame(rows)


def _median_or_none(values: pd.Series) -> float | None:
    """The median of the runs' values when at least half of them have one (as Table
    summary_results' convergence step: ``None`` when half the runs or more never converged)."""
    v = pd.to_numeric(values, errors="coerce")
    if v.notna().sum() * 2 <= len(v):
        return None
    return float(np.median(v.dropna()))


def _range_cell(v: pd.Series) -> str:
    """``median [min-max]`` of whole numbers, ``"-"`` when empty."""
    if v.empty:
        return "-"
    return f"{np.median(v):g} [{v.min():g}-{v.max():g}]"


def fov_diagnosis_frame(rows: list[dict]) -> pd.DataFrame:
    """Table fov_diagnosis (:func:`wag.studies.fov.diagnose`): ranks as whole cells, shares of
    the route's steps as percentages (one decimal)."""
    frame = pd.DataFrame(rows)
    if frame.empty:
        return frame
    for c in frame.columns:
        if "rank" in c:
            frame[c] = frame[c].map(lambda v: f"{v:,.0f}")
        elif "top 1 %" in c or "bin" in c:
            frame[c] = frame[c].map(lambda v: f"{100 * v:.1f} %")
    frame["cells"] = frame["cells"].map(lambda v: f"{v:,}")
    return frame


def _median_cell(runs: pd.DataFrame, column: str, decimals: int = 1) -> str:
    """The median of ``column`` over the runs that have it (``decimals`` places); ``"n/a"`` when
    none does (a planar system has no heading)."""
    if column not in runs:
        return "n/a"
    v = pd.to_numeric(runs[column], errors="coerce").dropna()
    return "n/a" if v.empty else f"{float(np.median(v)):,.{decimals}f}"


#: Table sing_acc's diagnostic column: the true tile's median rank along the route
RANK_COLUMN = "true tile's median rank on the route (0 = first, of 256)"


def sing_acc_frame(agg: pd.DataFrame) -> pd.DataFrame:
    """Table sing_acc: average error on the Singapore path; CVM-Net's row holds the paper's number
    only (we have no CVM-Net); our baseline system is shown as its stand-in, labelled as such."""
    have = agg[agg["experiment"] == "singapore"]
    rows = [
        {
            "system": "CVM-Net (Hu et al.)",
            "average error (m), ours": "n/a (not reimplemented)",
            "average error (m), paper": _fmt_paper(PAPER_SINGAPORE["cvm-net"]["average_error_m"]),
            "final error (m), ours": "n/a",
            RANK_COLUMN: "n/a",
        }
    ]
    for system in ("baseline", "wag", "wag-fine", "no-trinomial", "odometry"):
        hit = have[have["system"] == system]
        if not len(hit):
            continue
        name = {"baseline": "Baseline (binomial + exponential; stand-in for CVM-Net)"}.get(
            system, SYSTEM_NAMES[system]
        )
        paper = _fmt_paper(PAPER_SINGAPORE["wag"]["average_error_m"]) if system == "wag" else "n/a"
        rows.append(
            {
                "system": name,
                "average error (m), ours": _ours(hit.iloc[0], "average_error_m"),
                "average error (m), paper": paper,
            }
        )
        rows[-1]["final error (m), ours"] = _ours(hit.iloc[0], "final_error_m")
        rank = hit.iloc[0].get("route_median_rank_median")
        rows[-1][RANK_COLUMN] = "n/a" if rank is None or pd.isna(rank) else f"{rank:g}"
    return pd.DataFrame(rows)


def compare_line(agg: pd.DataFrame, experiment: str, system: str, metric: str) -> str:
    """One sentence: our value (median [range] over seeds) beside the paper's, e.g. for a notebook.

    For the Singapore baseline the paper's number is CVM-Net's (the system it stands in for).
    """
    name = SYSTEM_NAMES.get(system, system)
    hit = agg[(agg["experiment"] == experiment) & (agg["system"] == system)]
    if not len(hit):
        return f"{name}, {experiment}: not run"
    row = hit.iloc[0]
    unit = " m" if metric.endswith("_m") else " steps"
    if experiment == "singapore" and system == "baseline":
        p = PAPER_SINGAPORE["cvm-net"].get(metric)
        paper = "n/a" if p is None else f"{_fmt_paper(p)}{unit} for CVM-Net"
    else:
        p = paper_value(experiment, system, metric)
        paper = "n/a" if p is None else (p if isinstance(p, str) else f"{_fmt_paper(p)}{unit}")
    return (
        f"{name}, {experiment}, {METRIC_LABELS[metric].split(' (')[0]}: {_ours(row, metric)}"
        f"{unit if metric != 'convergence_step' else ''} over {int(row['n_seeds'])} seed(s) "
        f"(paper: {paper})"
    )


def markdown_table(frame: pd.DataFrame, floatfmt: str = ".4g") -> str:
    """A GitHub Markdown table of ``frame`` (no index); floats formatted with ``floatfmt``."""

    def cell(v) -> str:
        if isinstance(v, float | np.floating):
            return "" if np.isnan(v) else format(float(v), floatfmt)
        return str(v).replace("|", "\\|")

    cols = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(" --- " for _ in cols) + "|"]
    lines += [
        "| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)
    ]
    return "\n".join(lines) + "\n"


def write_table(
    frame: pd.DataFrame, out_dir: Path, name: str, note: str = "", floatfmt: str = ".4g"
) -> list[Path]:
    """Write ``table_<name>.md`` (a Markdown table, then ``note``) and ``table_<name>.csv``."""
    md = Path(out_dir) / f"table_{name}.md"
    csv = md.with_suffix(".csv")
    write_text(md, markdown_table(frame, floatfmt) + ("\n" + note.strip() + "\n" if note else ""))
    write_text(csv, frame.to_csv(index=False))
    return [md, csv]
