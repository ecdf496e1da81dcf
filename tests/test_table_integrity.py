"""``wag table`` hides nothing (issue 25, section 2): every summary it cannot read is said, one
line naming the file and the run to redo, and runs made with different settings are separate,
numbered rows, never pooled, each row's medians those of its own runs (recomputed here from the
summaries), while the runs of several unseen worlds of one preset still pool.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from synthetic_runs import conf_for, run

from wag.experiments import aggregate, format_results, load_summaries, run_paths
from wag.experiments.table import SummaryWarning, pool_key, precision_rows

EXPERIMENT = "chicago-c1"


def metric(runs, seeds, name="final_error_m", world_seed=0):
    return [
        json.loads(run_paths(runs, EXPERIMENT, "wag", k, world_seed)["summary"].read_text())[
            "metrics"
        ][name]
        for k in seeds
    ]


def test_every_unreadable_summary_is_said_and_left_out(tmp_path, capsys):
    from wag.cli import main

    for seed in range(5):
        run(conf_for(max_steps=8), seed, tmp_path)
    p = {k: run_paths(tmp_path, EXPERIMENT, "wag", k)["summary"] for k in range(5)}
    p[1].write_text(p[1].read_text()[:40])  # cut short
    p[3].write_text("[1, 2]")  # JSON, not a summary
    p[4].write_bytes(b"\xff\xfe\x00junk")  # not text
    stale = p[0].with_name(f".{p[0].name}.tmp-k1l2m3.json")  # a killed write's temporary
    stale.write_bytes(p[0].read_bytes())  # a complete copy: not one more run
    with pytest.warns(SummaryWarning) as caught:
        df = load_summaries(tmp_path)
    assert sorted(df["seed"]) == [0, 2] and len(caught) == 3
    assert main(["table", "--runs-dir", str(tmp_path), "--csv", str(tmp_path / "t.csv")]) == 0
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 3 and all(line.startswith("wag table: warning: ") for line in lines)
    for k, why in ((1, "not valid JSON"), (3, "not a run summary"), (4, "not text")):
        (line,) = [x for x in lines if str(p[k]) in x]
        assert why in line and f"--seeds {k} " in line and "--overwrite" in line
    table = pd.read_csv(tmp_path / "t.csv")
    assert table["n_seeds"].tolist() == [2]
    assert table["final_error_m_median"][0] == pytest.approx(np.median(metric(tmp_path, [0, 2])))


def test_runs_with_different_settings_are_separate_rows(tmp_path, capsys):
    from wag.cli import main

    groups = {2000: [0, 1], 2001: [2, 3, 4]}  # e.g. a rerun killed after two seeds
    for n, seeds in groups.items():
        for seed in seeds:
            run(conf_for(max_steps=8, n_particles=n), seed, tmp_path)
    agg = aggregate(load_summaries(tmp_path))
    assert agg["n_seeds"].tolist() == [2, 3] and agg["variant"].tolist() == [1, 2]
    for (_, row), seeds in zip(agg.iterrows(), groups.values(), strict=True):
        for m in ("final_error_m", "average_error_m"):
            v = metric(tmp_path, seeds, m)
            assert row[f"{m}_median"] == pytest.approx(np.median(v))
            assert row[f"{m}_min"] == pytest.approx(min(v))
    assert agg["settings"].tolist() == ["n_particles=2000", "n_particles=2001"]
    text = format_results(agg)
    rows = [line for line in text.splitlines() if line.startswith(EXPERIMENT)]
    assert [r.split()[1:4] for r in rows if " wag " in r] == [
        ["wag", "[1]", "2"],
        ["wag", "[2]", "3"],
    ]
    assert "chicago-c1 wag [1]: n_particles=2000" in text
    assert "chicago-c1 wag [2]: n_particles=2001" in text and "not pooled" in text
    prec = precision_rows(tmp_path)
    assert prec["variant"].tolist() == [1, 2] and prec["n_runs"].tolist() == [2, 3]
    assert main(["table", "--runs-dir", str(tmp_path), "--precision"]) == 0
    out = capsys.readouterr().out
    assert "wag [1]" in out and "wag [2]" in out


def test_world_seeds_still_pool_and_the_pool_key_ignores_only_them(tmp_path):
    for world in (0, 1):
        run(conf_for(max_steps=8, world={"seed": world}), 0, tmp_path)
    agg = aggregate(load_summaries(tmp_path))
    assert agg["n_seeds"].tolist() == [1 + 1] and agg["n_worlds"].tolist() == [2]
    assert agg["variant"].tolist() == [0]
    s = json.loads(run_paths(tmp_path, EXPERIMENT, "wag", 0)["summary"].read_text())
    s["fingerprint"] = {"checkpoint_sha256": "a" * 64, "world": "chicago-seed0-v1-abc"}
    other_world = {
        **s,
        "config": {**s["config"], "world": {**s["config"]["world"], "seed": 7}},
        "fingerprint": {"checkpoint_sha256": "a" * 64, "world": "chicago-seed7-v1-abc"},
    }
    assert pool_key(s) == pool_key(other_world)
    retrained = {**s, "fingerprint": {**s["fingerprint"], "checkpoint_sha256": "b" * 64}}
    new_generator = {**s, "fingerprint": {**s["fingerprint"], "world": "chicago-seed0-v2-abc"}}
    assert len({pool_key(s), pool_key(retrained), pool_key(new_generator)}) == 3
