"""The soak benchmark (``benchmarks/bench_soak.py --quick``) end to end: 300 steps of a drive on
the synthetic Singapore through ``wag localize``, and a ``--realtime`` run of 241 images in 1.2
seconds (which drops frames), under a temporary data root; its report's numbers against their
recomputation from the runs' per-step tables and memory samples (percentiles by sorting, the
slope in closed form, the episodes by a plain loop)."""

from __future__ import annotations

import importlib
import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytestmark = pytest.mark.slow

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
#: the stages a step's latency sums (t_metrics_s is inside t_callbacks_s)
STAGES = ("t_decode_s", "t_prepare_s", "t_embed_s", "t_similarity_s", "t_fine_s", "t_filter_s")
STAGES += ("t_callbacks_s",)


@pytest.fixture(scope="module")
def soak(tmp_path_factory):
    """``(bench_soak module, report dict, out folder, seconds)`` of one quick run."""
    root = tmp_path_factory.mktemp("soak")
    mp = pytest.MonkeyPatch()
    mp.setenv("WAG_DATA", str(root / "data"))
    mp.setenv("WAG_BENCH_REPORT", "0")
    mp.syspath_prepend(str(BENCH))
    mod = importlib.import_module("bench_soak")
    argv = ["--quick", "--cache", str(root / "cache"), "--out", str(root / "out")]
    # 241 images in 1.2 s (200 a second): more than the localiser steps, so frames are dropped
    argv += ["--realtime-min", "0.02", "--speed", "2000", "--no-publish", "-q"]
    t0 = time.perf_counter()
    assert mod.main(argv) == 0
    took = time.perf_counter() - t0
    yield mod, json.loads((root / "out" / "soak.json").read_text()), root, took
    mp.undo()


def percentile(x: np.ndarray, q: float) -> float:
    """The ``q``-th percentile by sorting: linear between the order statistics at rank
    ``q / 100 (n - 1)``."""
    s = np.sort(np.asarray(x, dtype=np.float64))
    r = q / 100 * (len(s) - 1)
    lo = math.floor(r)
    hi = min(lo + 1, len(s) - 1)
    return float(s[lo] + (r - lo) * (s[hi] - s[lo]))


def episodes_by_loop(lost, err) -> list[tuple[int, int, int | None]]:
    """Lost episodes (score > 0.5 for >= 3 steps in a row) and their recovery (error < 60 m
    from the episode's end, before the next episode), one step at a time."""
    runs, start = [], None
    for t, v in enumerate([*lost, 0.0]):
        if v > 0.5 and start is None:
            start = t
        elif not v > 0.5 and start is not None:
            if t - start >= 3:
                runs.append((start, t))
            start = None
    out = []
    for k, (a, b) in enumerate(runs):
        stop = runs[k + 1][0] if k + 1 < len(runs) else len(lost)
        rec = next((t for t in range(b, stop) if err[t] < 60.0), None)
        out.append((a, b, rec))
    return out


def test_quick_soak_reports_what_its_tables_and_samples_hold(soak):
    mod, rep, root, took = soak
    assert took < 90, f"the quick soak took {took:.0f} s (about 40 s on 2 shared cores)"
    assert rep["quick"] and rep["drive"]["n_images"] == 300 and rep["cores"] >= 1
    assert "Warm" in rep["state"] and rep["cpu"] in rep["machine"]
    for name, run in rep["runs"].items():
        table = pd.read_parquet(run["table"])
        summary = json.loads(Path(run["summary"]).read_text())
        assert run["n_steps"] == len(table)
        assert (len(table) == 300) if name == "fast" else (2 <= len(table) <= 241)  # drops
        ms = 1e3 * sum(table[c].to_numpy(dtype=np.float64) for c in STAGES)
        want = {"p50": float(np.median(ms)), "p99": percentile(ms, 99), "max": float(ms.max())}
        assert run["latency_ms"] == pytest.approx(want, rel=1e-12)
        wins = run["windows"]
        row = table["frame" if "frame" in table else "step"]  # the drive's row of each step
        assert [w["n"] for w in wins] == [len(g) for _, g in table.groupby(row // 100)]
        step = row.to_numpy()
        for w in wins:
            sel = ms[(step >= w["first_step"]) & (step <= w["last_step"])]
            assert len(sel) == w["n"] and w["max"] == pytest.approx(sel.max())
            assert w["p50"] == pytest.approx(np.median(sel))
            assert w["p99"] == pytest.approx(percentile(sel, 99))
        a = np.array(run["rss_samples"], dtype=np.float64)
        assert len(a) >= 3 and (a[:, 2] > 0).all() and np.all(np.diff(a[:, 0]) > 0)
        rss = run["rss"]
        assert rss["max_mb"] == pytest.approx(a[:, 2].max() / 1e6)
        loop = a[(a[:, 1] >= 100) & (a[:, 1] < run["n_steps"])]
        if len(loop):  # the progress bar was read: samples inside the loop, past step 100
            assert name == "realtime" or len(loop) >= 2
            assert rss["start_mb"] == pytest.approx(loop[0, 2] / 1e6)
            assert rss["end_mb"] == pytest.approx(loop[-1, 2] / 1e6)
            x, y = loop[:, 1], loop[:, 2] / 1e6
            if len(loop) >= 2 and np.ptp(x) > 0:
                slope = ((x - x.mean()) * (y - y.mean())).sum() / ((x - x.mean()) ** 2).sum()
                assert rss["slope_mb_per_1000_steps"] == pytest.approx(1e3 * slope, abs=1e-9)
        else:  # a realtime run that stepped too few frames (the frames it drops depend on the
            # machine's speed) has no sample past step 100
            assert name == "realtime" and rss["start_mb"] is None
        if "lost" in table:
            err = table["error_m"].to_numpy()
            eps = episodes_by_loop(table["lost"].to_numpy(), err)
            assert run["lost"]["episodes"] == len(eps)
            assert run["lost"]["recovered"] == sum(e[2] is not None for e in eps)
        else:
            assert run["lost"]["episodes"] is None
        assert run["frames_dropped"] == summary.get("frames_dropped")
        if "dropped" in table:
            assert run["frames_dropped"] == table["dropped"].sum()
    md = (root / "out" / "soak.md").read_text()
    fast = rep["runs"]["fast"]
    assert "| fast | 300 |" in md and ("n/a" in md) == (not fast["lost"]["column"])
    spec = mod.DriveSpec("singapore", 0, 0, 300, 10.0, tuple(rep["drive"]["size"]))
    assert mod.ensure_drive(spec, root / "cache", progress=False) == (
        Path(rep["drive"]["folder"]),
        False,
    )  # a whole drive is reused


def test_lost_episodes_against_a_hand_count(soak):
    mod = soak[0]
    lost = np.array([0, 0.6, 0.7, 0.8, 0, 0.9, 0.9, 0, 0.6, 0.6, 0.6, 0.6, 0, 0, 0.7, 0.7, 0.7])
    err = np.array([5, 900, 900, 900, 80, 70, 50, 40, 900, 900, 900, 20, 900, 30, 9, 9, 9.0])
    # runs of > 0.5: 1-3 (3 steps: an episode), 5-6 (2: not), 8-11 (4), 14-16 (3, at the end)
    want = [(1, 4, 6), (8, 12, 13), (14, 17, None)]
    assert mod.lost_episodes(lost, err) == want == episodes_by_loop(lost, err)
    assert [e[2] for e in mod.lost_episodes(lost, None)] == [None] * 3
