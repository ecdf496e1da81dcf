"""The sigma / beta sensitivity study: aggregation against hand counts, the sweep's runs and their
reuse (quick mode: the synthetic similarity, no network), the figure's plotted data, the command.

No test needs the shipped networks: the configurations point ``system.checkpoint`` at an empty
``.pt`` file (the synthetic inputs never open it).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pandas as pd
import pytest

from wag.experiments.runner import run_experiment
from wag.figures.sensitivity import fig_sensitivity
from wag.studies import sensitivity as sens
from wag.studies.runs import QUICK_OVERRIDES
from wag.studies.synthetic import synthetic_fingerprint, synthetic_prepare
from wag.system.presets import make_config


@pytest.fixture
def net(tmp_path) -> str:
    """An existing ``.pt`` path for ``system.checkpoint`` (validated to exist, never read)."""
    path = tmp_path / "net.pt"
    path.write_bytes(b"")
    return str(path)


def _median(values: list[float]) -> float:
    """The median by hand: the middle value, or the mean of the two middle ones."""
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2


def _row(kind, value, world, seed, conv, step, avg, final) -> dict:
    return dict(zip(sens.ROW_COLUMNS, (kind, value, world, seed, conv, step, avg, final)))


# -- aggregation -----------------------------------------------------------------------------


def test_table_of_a_small_hand_example() -> None:
    nan = math.nan
    rows = pd.DataFrame(
        [
            _row("sigma", 0.1, 0, 0, True, 10.0, 100.0, 20.0),
            _row("sigma", 0.1, 0, 1, False, nan, 900.0, 800.0),
            _row("sigma", 0.1, 1, 0, True, 30.0, 200.0, 40.0),
            _row("sigma", 0.1, 1, 1, True, 50.0, 300.0, 10.0),
            _row("sigma", 0.02, 0, 0, False, nan, 5000.0, 4000.0),
            _row("beta", 5.0, 3, 0, False, nan, 1.0, 2.0),
            _row("beta", 5.0, 3, 1, False, nan, 3.0, 4.0),
        ]
    )
    t = sens.sensitivity_table(rows, {"sigma": 0.112})
    assert list(t.columns) == list(sens.TABLE_COLUMNS)
    assert list(zip(t["kind"], t["value"])) == [("sigma", 0.02), ("sigma", 0.1), ("beta", 5.0)]
    s01 = t.iloc[1]
    assert (s01["runs"], s01["worlds"], s01["converged"]) == (4, 2, 3)
    assert s01["convergence_rate"] == 0.75
    assert s01["convergence_step_median"] == 30.0  # of 10, 30, 50: the converged runs only
    assert s01["average_error_m_median"] == 250.0  # of 100, 200, 300, 900
    assert s01["final_error_m_median"] == 30.0  # of 10, 20, 40, 800
    assert s01["fitted"] == 0.112 and t.iloc[0]["fitted"] == 0.112
    assert math.isnan(t.iloc[0]["convergence_step_median"])  # none converged
    assert t.iloc[0]["convergence_rate"] == 0.0 and t.iloc[0]["average_error_m_median"] == 5000
    b = t.iloc[2]
    assert (b["runs"], b["worlds"], b["average_error_m_median"]) == (2, 1, 2.0)
    assert math.isnan(b["fitted"])  # no fitted beta given
    text = sens.format_sensitivity(t)
    assert "sigma = 0.112" in text and "<- fitted" in text.splitlines()[3]  # the 0.1 row


def test_table_matches_a_brute_force_loop_over_random_rows() -> None:
    rng = np.random.default_rng(7)
    rows = []
    for kind, values in (("sigma", (0.05, 0.1, 0.2)), ("beta", (1.0, 10.0))):
        for v in values:
            for w in range(3):
                for k in range(int(rng.integers(1, 4))):
                    conv = bool(rng.random() < 0.5)
                    step = float(rng.integers(0, 200)) if conv else math.nan
                    rows.append(_row(kind, v, w, k, conv, step, *rng.uniform(1, 3000, 2)))
    frame = pd.DataFrame(rows).sample(frac=1.0, random_state=3)  # any order in
    t = sens.sensitivity_table(frame)
    for r in t.itertuples(index=False):
        mine = [x for x in rows if x["kind"] == r.kind and x["value"] == r.value]
        conv = [x for x in mine if x["converged"]]
        assert r.runs == len(mine) and r.converged == len(conv)
        assert r.worlds == len({x["world_seed"] for x in mine})
        assert r.convergence_rate == pytest.approx(len(conv) / len(mine))
        want = _median([x["convergence_step"] for x in conv]) if conv else math.nan
        np.testing.assert_equal(r.convergence_step_median, want)
        assert r.average_error_m_median == pytest.approx(
            _median([x["average_error_m"] for x in mine])
        )
        assert r.final_error_m_median == pytest.approx(_median([x["final_error_m"] for x in mine]))
    assert len(t) == 5 and list(t["value"]) == sorted(t["value"][:3]) + sorted(t["value"][3:])


def test_values_and_overrides_are_checked() -> None:
    assert sens.check_values("sigma", ["0.05", 0.1]) == [0.05, 0.1]
    for bad, match in (
        ([0.0], "must be a finite number > 0"),
        (["abc"], "'abc': must be"),
        ([math.inf], "must be a finite"),
        ([0.1, 0.1000000001], "given twice"),
        ([], "no sigma values"),
    ):
        with pytest.raises(ValueError, match=match):
            sens.check_values("sigma", bad)
    with pytest.raises(ValueError, match="unknown sweep 'gamma'"):
        sens.check_values("gamma", [1.0])
    with pytest.raises(ValueError, match="system.measurement is set by the sweep"):
        sens.check_overrides({"system": {"measurement": {"sigma": 0.2}}})
    with pytest.raises(ValueError, match="world.seed is set by the sweep"):
        sens.check_overrides({"world": {"seed": 3}})
    sens.check_overrides({"world": {"preset": "chicago"}, "system": {"checkpoint": "x"}})
    assert sens.value_name(0.05) == "0.05" and sens.value_name(50.0) == "50"


def test_fitted_values_come_from_each_systems_own_network_never_computed(monkeypatch) -> None:
    from wag.system import fits as fits_mod

    nets = {"wag": "T.pt", "baseline": "B.pt"}
    monkeypatch.setattr(
        sens, "make_config", lambda e, s, o=None: {"system": {"checkpoint": nets[s]}}
    )
    fits = {"T.pt": {"sigma": 0.11, "beta": 9.0}, "B.pt": {"sigma": 0.5, "beta": 1.3}}
    seen = []

    def fake_fit(name, progress=True, use_shipped=True, compute=True):
        seen.append((name, compute))
        return fits.get(name)

    monkeypatch.setattr(fits_mod, "measurement_fit", fake_fit)
    assert sens.fitted_values() == {"sigma": 0.11, "beta": 1.3}
    assert sorted(seen) == [("B.pt", False), ("T.pt", False)]
    fits.pop("B.pt")
    assert sens.fitted_values() == {"sigma": 0.11, "beta": None}


# -- the sweep -------------------------------------------------------------------------------


def test_quick_sweep_writes_a_folder_per_value_reuses_its_runs_and_prepares_once_per_network(
    tmp_path, net
) -> None:
    calls: list[tuple[str, int]] = []

    def prepare(conf):
        calls.append((conf["system"]["checkpoint"] + conf["system"]["name"], conf["world"]["seed"]))
        return synthetic_prepare(conf)

    overrides = {**QUICK_OVERRIDES, "max_steps": 8, "system": {"checkpoint": net}}
    grids = {"sigma": [0.2, 0.03], "beta": [4.0]}
    args = ([0, 1], [0, 1], tmp_path / "runs", "singapore", prepare, synthetic_fingerprint)
    rows = sens.sweeps(grids, *args, overrides, progress=False)
    # one preparation per (world, network), whatever the number of values
    assert sorted(calls) == sorted((net + s, w) for s in ("wag", "baseline") for w in (0, 1))
    assert list(rows.columns) == list(sens.ROW_COLUMNS)
    expect = [(k, v, w, s) for k, vs in grids.items() for v in sorted(vs) for w in (0, 1)
              for s in (0, 1)]  # fmt: skip
    assert list(zip(rows["kind"], rows["value"], rows["world_seed"], rows["seed"])) == expect
    summaries = {}
    for r in rows.itertuples(index=False):
        system = sens.SYSTEM_OF[r.kind]
        name = f"{system}{f'-w{r.world_seed}' if r.world_seed else ''}-seed{r.seed}.json"
        path = tmp_path / "runs" / "sensitivity" / f"{r.kind}-{r.value:g}" / "singapore" / name
        s = json.loads(path.read_text())
        summaries[path] = path.stat().st_mtime_ns
        assert s["config"]["system"]["measurement"][r.kind] == r.value
        assert s["config"]["world"]["seed"] == r.world_seed
        assert s["provenance"]["measurement"][r.kind] == r.value
        m = s["metrics"]
        assert r.converged == m["converged"] and r.average_error_m == m["average_error_m"]
        assert r.final_error_m == m["final_error_m"]
        step = m["convergence_step"]
        np.testing.assert_equal(r.convergence_step, math.nan if step is None else step)
        assert not path.with_suffix(".rrd").exists()  # no recordings
    assert len(summaries) == len(rows) == 12
    assert sorted(p.name for p in (tmp_path / "runs" / "sensitivity").iterdir()) == [
        "beta-4",
        "sigma-0.03",
        "sigma-0.2",
    ]
    # the shared inputs are those a fresh preparation gives: the same run, made alone
    conf = make_config("singapore", "wag", {**overrides, "system": {"checkpoint": net,
                       "measurement": {"sigma": 0.03}}, "world": {"seed": 1}})  # fmt: skip
    alone = run_experiment(
        conf,
        1,
        tmp_path / "alone",
        rerun=False,
        progress=False,
        prepare=synthetic_prepare,
        fingerprint=synthetic_fingerprint(conf),
    )
    hit = rows[(rows["kind"] == "sigma") & (rows["value"] == 0.03) & (rows["world_seed"] == 1)]
    assert json.loads(alone.read_text())["metrics"]["average_error_m"] == float(
        hit[hit["seed"] == 1]["average_error_m"].iloc[0]
    )
    # a second call reuses every run: nothing prepared, nothing rewritten, the same rows
    calls.clear()
    again = sens.sweeps(grids, *args, overrides, progress=False)
    assert calls == [] and again.equals(rows)
    assert all(p.stat().st_mtime_ns == t for p, t in summaries.items())
    # one sweep alone: the rows of its kind
    one = sens.sweep("beta", [4.0], [0], [1], *args[2:], overrides, progress=False)
    assert one.equals(rows[(rows["kind"] == "beta") & (rows["world_seed"] == 0) &
                           (rows["seed"] == 1)].reset_index(drop=True))  # fmt: skip
    assert calls == []


def test_the_filter_uses_the_swept_beta(tmp_path, net) -> None:
    """Different betas give different runs (the synthetic preparation alone would fit its own),
    and the inputs of a value equal a fresh preparation with that model."""
    from wag.filter.measurement import ExponentialModel

    overrides = {**QUICK_OVERRIDES, "max_steps": 10, "system": {"checkpoint": net}}
    conf = sens.sweep_config("singapore", "beta", 3.0, 0, overrides)
    inputs = sens.shared_inputs(synthetic_prepare)(conf)
    assert inputs.measurement == ExponentialModel(beta=3.0)
    fresh = synthetic_prepare(conf)
    np.testing.assert_array_equal(inputs.queries, fresh.queries)
    sim = np.linspace(-1.0, 1.0, 5)
    np.testing.assert_allclose(
        inputs.measurement.tile_log_likelihood(sim), math.log(3.0) - 3.0 * np.sqrt(2 - 2 * sim)
    )
    rows = sens.sweep("beta", [0.5, 50.0], [0], [0], tmp_path, "singapore", synthetic_prepare,
                      synthetic_fingerprint, overrides, progress=False)  # fmt: skip
    assert rows["average_error_m"].nunique() == 2


# -- the figure ------------------------------------------------------------------------------


def _lines(ax) -> dict[str, object]:
    return {str(ln.get_label()): ln for ln in ax.get_lines()}


def test_figure_draws_the_tables_rates_errors_and_marks() -> None:
    table = pd.DataFrame(
        {
            "kind": ["sigma", "sigma", "sigma", "beta", "beta"],
            "value": [0.3, 0.03, 0.1, 2.0, 20.0],  # out of order: the figure sorts
            "runs": [15, 15, 15, 15, 15],
            "convergence_rate": [0.2, 0.6, 1.0, 0.0, 1 / 3],
            "average_error_m_median": [900.0, 300.0, 40.0, 2000.0, 1500.0],
            "fitted": [0.112, 0.112, 0.112, math.nan, math.nan],
        }
    )
    fig = fig_sensitivity(table, fitted={"beta": 1.27})
    rate_s, rate_b, err_s, err_b = fig.axes[:4]
    wag, base = "WAG (trinomial + Gaussian)", "baseline (binomial + exponential)"
    np.testing.assert_allclose(_lines(rate_s)[wag].get_xdata(), [0.03, 0.1, 0.3])
    np.testing.assert_allclose(_lines(rate_s)[wag].get_ydata(), [60.0, 100.0, 20.0])
    np.testing.assert_allclose(_lines(err_s)[wag].get_ydata(), [300.0, 40.0, 900.0])
    np.testing.assert_allclose(_lines(rate_b)[base].get_ydata(), [0.0, 100 / 3])
    np.testing.assert_allclose(_lines(err_b)[base].get_xdata(), [2.0, 20.0])
    assert all(ax.get_xscale() == "log" for ax in fig.axes[:4])
    # the paper's sigma on the sigma panels only; the fitted values from the table or the argument
    assert list(_lines(rate_s)["paper: $\\sigma$ = 0.1"].get_xdata()) == [0.1, 0.1]
    assert list(_lines(rate_s)["fitted: $\\sigma$ = 0.112"].get_xdata()) == [0.112, 0.112]
    assert list(_lines(rate_b)["fitted: $\\beta$ = 1.27"].get_xdata()) == [1.27, 1.27]
    assert not any("paper" in k for k in _lines(rate_b))
    assert len(err_s.get_lines()) == 3 and len(err_b.get_lines()) == 2  # curve and marks
    assert "15 runs per value" in rate_s.get_title()
    assert err_s.get_yscale() == "log" and err_b.get_yscale() == "linear"  # over a decade or not
    # no fitted value known: no mark
    empty = fig_sensitivity(table.assign(fitted=math.nan))
    assert [k for k in _lines(empty.axes[1]) if "fitted" in k] == []


# -- the command -----------------------------------------------------------------------------

CLI = ["sensitivity", "--runs-dir", "{tmp}/runs", "--quiet"]
CLI_CASES = [
    (["--sigmas", "abc"], "--sigmas 'abc': sigma value 'abc': must be a finite number > 0"),
    (["--betas", "1,0"], "--betas '1,0': beta value '0': must be"),
    (["--sigmas", "0.1,0.10"], "given twice"),
    (["--sigmas", "none", "--betas", "none"], "nothing to sweep"),
    (["--world-seeds", "3-1"], "bad seed range '3-1'"),
    (["--seeds", "x"], "--seeds/--world-seeds 'x'"),
    (["--set", "system.measurement.sigma=0.2"], "system.measurement is set by the sweep"),
    (["--set", "world.seed=2"], "world.seed is set by the sweep"),
    (["--csv", "{tmp}/a-file/t.csv"], "--csv {tmp}/a-file/t.csv: cannot write"),
    (["--runs-dir", "{tmp}/a-file/runs"], "--runs-dir {tmp}/a-file/runs: cannot write"),
    (["--experiment", "nosuch", "--quick"], "unknown experiment 'nosuch'"),
]


@pytest.mark.parametrize("extra, expected", CLI_CASES, ids=[c[1][:24] for c in CLI_CASES])
def test_command_rejects_bad_input_in_one_line_before_any_work(
    extra, expected, tmp_path, monkeypatch, capsys
) -> None:
    from wag.cli import main

    (tmp_path / "a-file").write_text("")
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    argv = [a.format(tmp=tmp_path) for a in [*CLI, *extra]]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert expected.format(tmp=tmp_path) in err, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("wag sensitivity: "), err
    assert not (tmp_path / "data").exists() and not (tmp_path / "runs").exists(), "work started"


def test_command_quick_prints_and_writes_the_table_of_its_runs(
    tmp_path, net, monkeypatch, capsys
) -> None:
    from wag.cli import main
    from wag.experiments.table import load_summaries

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    csv = tmp_path / "out" / "t.csv"
    argv = ["sensitivity", "--quick", "--experiment", "singapore", "--sigmas", "0.05,0.5"]
    argv += ["--betas", "none", "--world-seeds", "0,2", "--seeds", "1"]
    argv += ["--runs-dir", str(tmp_path / "runs"), "--csv", str(csv), "-q"]
    argv += ["--set", f"system.checkpoint={net}", "--set", "max_steps=6"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "4 runs in" in out and "QUICK mode" in out and "sigma      0.5" in out
    got = pd.read_csv(csv)
    want = []  # read back from the summaries under each value's folder
    for v in (0.05, 0.5):
        s = load_summaries(sens.value_dir(tmp_path / "runs", "sigma", v))
        assert sorted(zip(s["world_seed"], s["seed"])) == [(0, 1), (2, 1)]
        want.append((v, len(s), s["converged"].mean(), _median(list(s["average_error_m"]))))
    assert list(zip(got["value"], got["runs"], got["convergence_rate"])) == [w[:3] for w in want]
    np.testing.assert_allclose(got["average_error_m_median"], [w[3] for w in want])
    assert got["fitted"].isna().all()  # quick mode: no fitted values
    assert not (tmp_path / "runs" / "sensitivity" / "beta-0.5").exists()
    assert os.path.exists(csv)
