"""Reading the runs' JSON summaries back for the tables: one row per summary, each with the key
of the settings its run was made with, so that :func:`wag.experiments.table.aggregate` never
pools runs of different settings, and every file that is not a readable summary said.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import pandas as pd

#: ``<system>[-w<N>]-seed<k>``: the name of a run's files.
_RUN_STEM = re.compile(r"^(?P<system>.+?)(?:-w(?P<world>\d+))?-seed(?P<seed>\d+)$")
#: The paper's metrics of a run, a column each in the tables.
METRICS = ("average_error_m", "final_error_m", "convergence_step")
#: A pose filter's heading metrics (:func:`wag.filter.steps.heading_metrics`; empty for a planar
#: run), read back beside :data:`METRICS`.
HEADING_METRICS = (
    "final_heading_error_deg",
    "final_heading_spread_deg",
    "post_convergence_heading_error_deg",
)
#: A kidnapped run's recovery metrics (:func:`wag.filter.steps.kidnap_metrics`; ``None`` in
#: the rows of other runs).
KIDNAP_METRICS = (
    "recovery_steps",
    "recovered",
    "error_at_kidnap_m",
    "max_lost_after_kidnap",
    "injected_total",
)


class SummaryWarning(UserWarning):
    """A run summary that cannot be read, left out of the table."""


def pool_key(summary: dict[str, Any]) -> str:
    """What runs must share to be pooled in one row: the hash of the run's configuration and its
    inputs' identity (checkpoint sha256, world version), all but the world seed (runs in several
    unseen worlds of a preset, ``--world-seeds``, are pooled)."""
    from wag.system.seeding import config_hash

    conf = json.loads(json.dumps(summary.get("config") or {}, default=str))
    world = conf.get("world") if isinstance(conf.get("world"), dict) else {}
    seed = world.pop("seed", None)
    fp = dict(summary.get("fingerprint") or {})
    if isinstance(fp.get("world"), str) and seed is not None:  # <preset>-seed<k>-<version>-...
        fp["world"] = fp["world"].replace(f"-seed{seed}-", "-seed*-", 1)
    return config_hash(conf, **fp)


def _unreadable(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    """``(summary, None)``, or ``(None, why it is not a run summary)``."""
    try:
        s = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        return None, f"unreadable ({exc.strerror or exc})"
    except UnicodeDecodeError:
        return None, "not text"
    except json.JSONDecodeError as exc:
        return None, f"not valid JSON ({exc.msg}, line {exc.lineno})"
    if not isinstance(s, dict):
        return None, "not a run summary (not a JSON object)"
    missing = [k for k in ("experiment", "system", "seed", "metrics") if k not in s]
    if missing or not isinstance(s["metrics"], dict):
        return None, f"not a run summary (no {missing[0] if missing else 'metrics object'})"
    return s, None


def _redo(path: Path) -> str:
    """The command that makes the run whose summary is ``path`` again."""
    m = _RUN_STEM.match(path.stem)
    if m is None:
        return f"delete {path}"
    worlds = f" --world-seeds {m['world']}" if m["world"] else ""
    return (
        f"redo it with `wag run {path.parent.name} --system {m['system']} --seeds {m['seed']}"
        f"{worlds} --runs-dir {path.parent.parent} --overwrite`, or delete it"
    )


def _warn(message: str) -> None:
    warnings.warn(message, SummaryWarning, stacklevel=3)


def load_summaries(
    runs_dir: str | Path,
    experiments: Iterable[str] | None = None,
    warn: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """One row per run summary ``runs_dir/<experiment>/<system>-seed<k>.json``, with its
    :func:`pool_key` (``config_key``). A file of that name that is not a readable summary is
    left out and said: ``warn(one line)`` per file (default: a :class:`SummaryWarning`)."""
    runs_dir = Path(runs_dir)
    wanted = set(experiments) if experiments else None
    warn = _warn if warn is None else warn
    rows = []
    for path in sorted(runs_dir.glob("*/*-seed*.json")):
        if path.name.startswith("."):  # a temporary file (wag.io.atomic_path), not a summary
            continue
        if wanted and path.parent.name not in wanted:
            continue
        s, why = _unreadable(path)
        if s is None:
            warn(f"{path}: {why}; left out of the table: {_redo(path)}")
            continue
        if wanted and s.get("experiment") not in wanted:
            continue
        rows.append(
            {
                "experiment": s["experiment"],
                "system": s["system"],
                "seed": s["seed"],
                "world_seed": int(((s.get("config") or {}).get("world") or {}).get("seed") or 0),
                **{
                    k: s["metrics"].get(k)
                    for k in (*METRICS, "converged", *HEADING_METRICS, *KIDNAP_METRICS)
                },
                "threshold_m": s["metrics"].get("convergence_threshold_m"),
                "route_median_rank": s["metrics"].get("route_median_rank"),
                "loop_s": (s.get("timings_s") or {}).get("loop"),
                "config_key": pool_key(s),
                "path": str(path),
            }
        )
    return pd.DataFrame(
        rows,
        columns=[
            "experiment",
            "system",
            "seed",
            "world_seed",
            *METRICS,
            "converged",
            *HEADING_METRICS,
            *KIDNAP_METRICS,
            "threshold_m",
            "route_median_rank",
            "loop_s",
            "config_key",
            "path",
        ],
    )


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a.b": value}`` of nested dicts."""
    if not isinstance(d, dict):
        return {prefix.rstrip("."): d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}."))
    return out


def _settings(path: Any) -> dict[str, Any]:
    """The flattened configuration and fingerprint of the summary at ``path`` (``{}``: none)."""
    try:
        s = json.loads(Path(path).read_text())
    except (OSError, TypeError, ValueError):
        return {}
    conf = dict(s.get("config") or {})
    if isinstance(conf.get("world"), dict):  # pooled across world seeds
        conf["world"] = {k: v for k, v in conf["world"].items() if k != "seed"}
    fp = {k: v for k, v in (s.get("fingerprint") or {}).items() if k != "world"}
    return {**_flat(conf), **_flat(fp)}


def _short(v: Any) -> str:
    text = json.dumps(v) if not isinstance(v, str) else v
    return text if len(text) <= 16 else text[:12] + "..."


def variant_notes(paths: list[Any], keys: list[str]) -> list[str]:
    """What differs between runs of one (experiment, system) made with different settings: per
    variant (one summary path each, with its :func:`pool_key`), ``"n_particles=20003"`` (the
    first three settings that differ, or the key when none can be told)."""
    settings = [_settings(p) for p in paths]
    names = sorted(set().union(*settings)) if settings else []
    differ = [n for n in names if len({json.dumps(s.get(n), default=str) for s in settings}) > 1]
    notes = []
    for s, key in zip(settings, keys, strict=True):
        parts = [f"{n}={_short(s.get(n))}" for n in differ[:3]]
        parts += [f"+{len(differ) - 3} more"] if len(differ) > 3 else []
        notes.append(", ".join(parts) if parts else f"config {key}")
    return notes
