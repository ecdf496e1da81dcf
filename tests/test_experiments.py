"""Experiments: presets, seeding, the run stage (determinism, skip, outputs) and the tables.

The run stage is exercised on a small synthetic scenario (``synthetic_runs``) whose tile
database is random unit vectors and whose query at each step is the true tile's vector plus
noise, so the result can be checked against independent computations (distances recomputed from
the table, a brute-force convergence loop, medians over seeds).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from synthetic_runs import GRID, N_STEPS, TIMING, conf_for, run, synthetic_inputs

from wag.config import ConfigError
from wag.experiments import (
    STEP_COLUMNS,
    aggregate,
    format_results,
    load_summaries,
    make_config,
    paper_value,
    parse_seeds,
    run_paths,
)
from wag.experiments.runner import initial_distribution
from wag.system.seeding import config_hash, rng_for


def test_presets_carry_the_papers_settings():
    c1 = make_config("chicago-c1", "wag")
    assert c1["n_particles"] == 100_000 and c1["odometry_noise_frac"] == 0.02
    assert c1["init"] == {"kind": "gaussian", "sigma_m": 2970.0, "offset_m": 1300.0}
    assert c1["system"] == {
        "name": "wag",
        "checkpoint": "trinomial",
        "measurement": {"kind": "gaussian", "sigma": 0.1, "beta": None},
        "filter": "particle",
    }
    sg = make_config("singapore", "baseline")
    assert sg["init"]["kind"] == "exact" and sg["odometry_noise_frac"] == 0.05
    assert sg["world"]["preset"] == "singapore"
    assert (  # Singapore's networks: trained on four other city styles (issue 13)
        sg["system"]["checkpoint"] == "multi-baseline"
        and sg["system"]["measurement"]["kind"] == "exponential"
    )
    ab = make_config("chicago-c2", "no-trinomial")
    assert (
        ab["system"]["checkpoint"] == "baseline"
        and ab["system"]["measurement"]["kind"] == "gaussian"
    )
    assert [make_config(f"chicago-c{k}", "wag")["route"] for k in (1, 2, 3)] == [
        "C-1",
        "C-2",
        "C-3",
    ]


def test_each_experiment_uses_its_networks():
    """Chicago keeps the networks of Chicago's worlds, Singapore the multi-style ones; none of
    Singapore's networks saw a Singapore-style world; --set system.checkpoint still wins."""
    from wag.nn import load_checkpoint
    from wag.studies.vigor_protocols import train_styles

    for exp in ("chicago-c1", "chicago-c2-global"):
        assert make_config(exp, "wag")["system"]["checkpoint"] == "trinomial"
        assert make_config(exp, "no-trinomial")["system"]["checkpoint"] == "baseline"
    nets = {
        s: make_config("singapore", s)["system"]["checkpoint"]
        for s in ("wag", "baseline", "no-trinomial", "odometry", "wag-grid")
    }
    assert nets == {
        "wag": "multi-trinomial",
        "baseline": "multi-baseline",
        "no-trinomial": "multi-baseline",
        "odometry": "multi-trinomial",
        "wag-grid": "multi-trinomial",
    }
    picked = make_config("singapore", "wag", {"system": {"checkpoint": "trinomial"}})
    assert picked["system"]["checkpoint"] == "trinomial"
    # the fine stage's network too: Chicago's triplet network in Chicago, the four styles' one in
    # Singapore (issue 25), and --set still wins
    assert make_config("chicago-c1", "wag-fine")["system"]["fine"]["checkpoint"] == "triplet"
    sg_fine = make_config("singapore", "wag-fine")["system"]
    assert sg_fine["checkpoint"] == "multi-trinomial"
    assert sg_fine["fine"]["checkpoint"] == "multi-triplet"
    over = {"system": {"fine": {"checkpoint": "triplet"}}}
    assert make_config("singapore", "wag-fine", over)["system"]["fine"]["checkpoint"] == "triplet"
    for name in ("multi-baseline", "multi-trinomial", "multi-triplet"):
        styles = train_styles(load_checkpoint(name, device="cpu")[1])
        assert set(styles) == {"manhattan", "seattle", "sanfrancisco", "chicago"}, styles
    for name in ("cross-baseline", "cross-trinomial"):
        assert train_styles(load_checkpoint(name, device="cpu")[1]) == ["manhattan", "seattle"]


def test_config_errors_name_the_bad_input():
    with pytest.raises(ConfigError, match="n_particle"):
        make_config("chicago-c1", "wag", {"n_particle": 10})
    with pytest.raises(ConfigError, match="valid experiments"):
        make_config("chicago-c9", "wag")
    with pytest.raises(ConfigError, match="valid systems"):
        make_config("chicago-c1", "wagg")
    with pytest.raises(ConfigError, match="storage_dtype"):
        make_config("chicago-c1", "wag", {"embedding": {"storage_dtype": "float16"}})
    with pytest.raises(ConfigError, match="sigma"):
        make_config("chicago-c1", "wag", {"system": {"measurement": {"sigma": -1}}})


def test_parse_seeds_and_errors():
    assert parse_seeds("0-9") == list(range(10))
    assert parse_seeds("3") == [3]
    assert parse_seeds("0,2,5-7,2") == [0, 2, 5, 6, 7]
    for bad in ("", "9-3", "a", "1-b"):
        with pytest.raises(ValueError, match="seed"):
            parse_seeds(bad)


def test_generators_are_stable_and_distinct():
    a = rng_for("filter", "chicago-c1", "wag", 0).random(4)
    assert np.array_equal(a, rng_for("filter", "chicago-c1", "wag", 0).random(4))
    assert not np.array_equal(a, rng_for("filter", "chicago-c1", "wag", 1).random(4))
    assert not np.array_equal(a, rng_for("filter", "chicago-c1", "baseline", 0).random(4))
    c = make_config("chicago-c1", "wag")
    assert config_hash(c, x=1) == config_hash(make_config("chicago-c1", "wag"), x=1)
    assert config_hash(c, x=1) != config_hash(c, x=2)


def test_initial_distribution_is_offset_by_the_papers_distance():
    conf = make_config("chicago-c1", "wag")
    start = np.array([5000.0, 7000.0])
    dirs = []
    for seed in range(20):
        init = initial_distribution(conf, start, seed)
        assert init["sigma_m"] == 2970.0
        d = init["mean_xy"] - start
        assert math.hypot(*d) == pytest.approx(1300.0, rel=1e-12)
        dirs.append(math.atan2(d[1], d[0]))
    assert np.ptp(dirs) > 3.0  # directions spread around the circle
    exact = initial_distribution(make_config("singapore", "wag"), start, 0)
    assert exact["kind"] == "exact" and np.array_equal(exact["xy"], start)


def test_run_writes_outputs_consistent_with_an_independent_recomputation(tmp_path):
    conf = conf_for()
    summary_path = run(conf, 0, tmp_path)
    paths = run_paths(tmp_path, "chicago-c1", "wag", 0)
    assert summary_path == paths["summary"]
    steps = pd.read_parquet(paths["table"])
    assert list(steps.columns) == list(STEP_COLUMNS) and len(steps) == N_STEPS
    s = json.loads(summary_path.read_text())
    err = np.hypot(steps["estimate_x"] - steps["truth_x"], steps["estimate_y"] - steps["truth_y"])
    np.testing.assert_allclose(steps["error_m"], err, rtol=1e-9)
    assert s["metrics"]["average_error_m"] == pytest.approx(err.mean(), rel=1e-9)
    assert s["metrics"]["final_error_m"] == pytest.approx(err.iloc[-1], rel=1e-9)
    # convergence: brute force over the per-step RMS column
    rms = steps["rms_to_truth_m"].to_list()
    expected = None
    for t in range(len(rms)):
        if all(r <= 60.0 for r in rms[t:]):
            expected = t
            break
    assert s["metrics"]["convergence_step"] == expected
    assert s["metrics"]["converged"] == (expected is not None)
    # the synthetic queries match their true tile: WAG locks on within a tile
    assert s["metrics"]["final_error_m"] < 60.0 and expected is not None
    assert s["config"] == conf and s["experiment"] == "chicago-c1" and s["system"] == "wag"
    assert s["provenance"] == {"synthetic": True}
    assert {"loop", "prepare", "similarity_per_step_median"} <= set(s["timings_s"])
    # the odometry columns are the truth displacement plus small (2 %) noise
    d_true = np.hypot(*np.diff(steps[["truth_x", "truth_y"]].to_numpy(), axis=0).T)
    d_odo = np.hypot(steps["odometry_x"][1:], steps["odometry_y"][1:])
    assert np.isnan(steps["odometry_x"][0]) and np.all(np.abs(d_odo - d_true) < 0.2 * d_true)
    # the true tile's similarity and rank, recomputed by brute force from the synthetic inputs
    inp = synthetic_inputs(conf)
    for t in (0, 7, N_STEPS - 1):
        s_all = inp.tiles.dequantized() @ inp.queries[t]
        k = int(GRID.index_of_xy(inp.truth_xy[t][None])[0])
        assert steps["true_similarity"][t] == pytest.approx(s_all[k], abs=1e-5)
        assert steps["true_rank"][t] == sum(1 for v in s_all if v > s_all[k] + 1e-6)
    assert s["metrics"]["route_top1"] == pytest.approx(np.mean(steps["true_rank"] == 0))


def test_same_seed_same_table_other_seed_other_table(tmp_path):
    conf = conf_for()
    run(conf, 3, tmp_path / "a")
    run(conf, 3, tmp_path / "b")
    a = pd.read_parquet(run_paths(tmp_path / "a", "chicago-c1", "wag", 3)["table"])
    b = pd.read_parquet(run_paths(tmp_path / "b", "chicago-c1", "wag", 3)["table"])
    pd.testing.assert_frame_equal(a.drop(columns=TIMING), b.drop(columns=TIMING))
    run(conf, 4, tmp_path / "a")
    c = pd.read_parquet(run_paths(tmp_path / "a", "chicago-c1", "wag", 4)["table"])
    assert not np.array_equal(a["estimate_x"].to_numpy(), c["estimate_x"].to_numpy())
    assert not np.array_equal(a["odometry_x"][1:].to_numpy(), c["odometry_x"][1:].to_numpy())


def test_systems_share_the_scenario_draws_of_a_seed(tmp_path):
    run(conf_for("wag"), 0, tmp_path)
    run(conf_for("baseline"), 0, tmp_path)
    w = pd.read_parquet(run_paths(tmp_path, "chicago-c1", "wag", 0)["table"])
    b = pd.read_parquet(run_paths(tmp_path, "chicago-c1", "baseline", 0)["table"])
    np.testing.assert_array_equal(w["odometry_x"], b["odometry_x"])
    sw = json.loads(run_paths(tmp_path, "chicago-c1", "wag", 0)["summary"].read_text())
    sb = json.loads(run_paths(tmp_path, "chicago-c1", "baseline", 0)["summary"].read_text())
    assert sw["init"] == sb["init"]
    assert not np.array_equal(w["estimate_x"], b["estimate_x"])


def test_done_runs_are_skipped_and_changed_configs_redone(tmp_path):
    calls: list = []
    conf = conf_for()
    p = run(conf, 0, tmp_path, calls)
    before = p.stat().st_mtime_ns
    assert run(conf, 0, tmp_path, calls) == p and len(calls) == 1 and p.stat().st_mtime_ns == before
    run(conf, 0, tmp_path, calls, overwrite=True)
    assert len(calls) == 2
    run(conf_for(n_particles=2000), 0, tmp_path, calls)  # another config hash: redone
    assert len(calls) == 3
    assert json.loads(p.read_text())["config"]["n_particles"] == 2000
    run_paths(tmp_path, "chicago-c1", "wag", 0)["table"].unlink()  # a missing table: redone
    run(conf_for(n_particles=2000), 0, tmp_path, calls)
    assert len(calls) == 4


def test_rerun_recording_is_written(tmp_path):
    from wag.rerun_log import read_steps

    run(conf_for(max_steps=6), 0, tmp_path, rerun=True)
    rrd = run_paths(tmp_path, "chicago-c1", "wag", 0)["rrd"]
    steps = read_steps(rrd)
    assert any(v == list(range(6)) for v in steps.values())


def test_table_aggregates_over_seeds_next_to_the_paper(tmp_path):
    for seed in range(3):
        run(conf_for("wag"), seed, tmp_path)
    run(conf_for("baseline"), 0, tmp_path)
    df = load_summaries(tmp_path)
    assert len(df) == 4
    agg = aggregate(df)
    w = agg[agg["system"] == "wag"].iloc[0]
    finals = [
        json.loads(run_paths(tmp_path, "chicago-c1", "wag", k)["summary"].read_text())["metrics"][
            "final_error_m"
        ]
        for k in range(3)
    ]
    assert w["n_seeds"] == 3
    assert w["final_error_m_median"] == pytest.approx(sorted(finals)[1])
    assert w["final_error_m_min"] == pytest.approx(min(finals))
    text = format_results(agg)
    assert "chicago-c1" in text and "Table summary_results" in text
    for number in (
        "| 314",
        "| 21",
        "| 74",
        "| 1529",
        "| 1236",
        "| 776",
        "| 146",
    ):  # the paper's C-1 figures
        assert number in text
    assert paper_value("singapore", "wag", "average_error_m") == 5.92
    assert paper_value("singapore", "baseline", "average_error_m") == 16.39
    assert paper_value("chicago-c2", "baseline", "convergence_step") == "-"
    assert paper_value("chicago-c1", "no-trinomial", "convergence_step") == 146.0


def test_non_converged_seeds_make_the_median_convergence_a_dash():
    df = pd.DataFrame(
        {
            "experiment": ["chicago-c1"] * 3,
            "system": ["baseline"] * 3,
            "seed": [0, 1, 2],
            "average_error_m": [1.0, 2.0, 3.0],
            "final_error_m": [1.0, 2.0, 3.0],
            "convergence_step": [10, None, None],
            "converged": [True, False, False],
        }
    )
    agg = aggregate(df)
    assert math.isinf(agg["convergence_step_median"][0]) and agg["convergence_step_min"][0] == 10
    assert agg["n_converged"][0] == 1


def test_cli_table_reprints(tmp_path, capsys):
    from wag.cli import main

    run(conf_for(), 0, tmp_path)
    assert main(["table", "--runs-dir", str(tmp_path), "--csv", str(tmp_path / "t.csv")]) == 0
    out = capsys.readouterr().out
    assert "chicago-c1" in out and "wag" in out and "1529" in out
    assert pd.read_csv(tmp_path / "t.csv")["n_seeds"].tolist() == [1]
    assert main(["table", "--runs-dir", str(tmp_path / "empty")]) == 2  # not a silent 0
    assert "--runs-dir" in capsys.readouterr().err
    assert main(["table", "chicago-c2", "--runs-dir", str(tmp_path)]) == 2
    assert "no run summaries of chicago-c2" in capsys.readouterr().err
    assert main(["run", "chicago-c9", "--runs-dir", str(tmp_path)]) == 2
    assert "unknown experiment" in capsys.readouterr().err


def test_load_run_and_load_steps_read_back_what_was_written(tmp_path):
    from wag.experiments import load_run, load_steps

    for seed in (0, 1):
        run(conf_for("wag"), seed, tmp_path)
    run(conf_for("baseline"), 0, tmp_path)
    r = load_run(tmp_path, "chicago-c1", "wag", 1)
    pd.testing.assert_frame_equal(
        r.steps, pd.read_parquet(run_paths(tmp_path, "chicago-c1", "wag", 1)["table"])
    )
    assert r.summary["seed"] == 1 and r.rrd is None
    # clouds: every particle of the 3,000 kept (fewer than the subsample size); the weighted mean
    # of the last cloud is the last estimate
    last_w = np.exp(r.clouds["last_log_weights"])
    assert r.clouds["last_xy"].shape == (3000, 2) and last_w.sum() == pytest.approx(1.0)
    est = last_w @ r.clouds["last_xy"].astype(np.float64)
    np.testing.assert_allclose(est, r.steps[["estimate_x", "estimate_y"]].iloc[-1], atol=1e-3)
    # the first cloud is the initial Gaussian: its mean is within a few sigma/sqrt(N) of init
    init = np.asarray(r.summary["init"]["mean_xy"])
    assert np.linalg.norm(r.clouds["first_xy"].mean(axis=0) - init) < 5 * 300.0 / math.sqrt(3000)
    long = load_steps(tmp_path, systems=["wag"])
    assert sorted(set(long["seed"])) == [0, 1] and set(long["system"]) == {"wag"}
    assert len(long) == 2 * N_STEPS and list(long.columns[:3]) == ["experiment", "system", "seed"]
    assert len(load_steps(tmp_path)) == 3 * N_STEPS
    with pytest.raises(FileNotFoundError, match="wag run chicago-c1 --system wag --seeds 7"):
        load_run(tmp_path, "chicago-c1", "wag", 7)


def test_global_experiments_start_from_a_uniform_prior_beside_the_papers_runs() -> None:
    from wag.cli.experiments import EXPERIMENT_GROUPS
    from wag.system.presets import PAPER_CHICAGO, make_config, paper_value

    for k in (1, 2, 3):
        name = f"chicago-c{k}-global"
        assert name in EXPERIMENT_GROUPS["global"]
        conf = make_config(name, "wag-grid")
        assert conf["init"]["kind"] == "uniform" and conf["route"] == f"C-{k}"
        assert conf["system"]["filter"] == "grid"
        want = PAPER_CHICAGO[f"chicago-c{k}"]["wag"]["convergence_step"]
        assert paper_value(name, "wag", "convergence_step") == want


def test_ship_fit_replaces_the_fit_of_a_retrained_network(tmp_path, monkeypatch):
    from wag.system import fits as fits_mod

    monkeypatch.setattr(fits_mod, "SHIPPED_FITS", tmp_path / "fits.json")
    fits = iter(
        [
            {"checkpoint": "multi-trinomial", "checkpoint_sha256": "aa", "sigma": 0.1},
            {"checkpoint": "multi-baseline", "checkpoint_sha256": "bb", "beta": 1.3},
            {"checkpoint": "multi-trinomial", "checkpoint_sha256": "cc", "sigma": 0.12},
        ]
    )
    monkeypatch.setattr(fits_mod, "measurement_fit", lambda *a, **k: {**next(fits), "source": "x"})
    for _ in range(3):
        fits_mod.ship_fit("ignored", progress=False)
    kept = json.loads((tmp_path / "fits.json").read_text())
    assert set(kept) == {"bb", "cc"} and kept["cc"]["sigma"] == 0.12
    assert "source" not in kept["cc"]
