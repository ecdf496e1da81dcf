"""Kidnapping (wag.world.kidnap, the chicago-c*-kidnap experiments, wag.studies.kidnap): the
kidnapped drive against its definition, the recovery metrics against a hand count, the run's
odometry not told of the jump, and the figure group's quick mode end to end."""

import json

import numpy as np
import pandas as pd
import pytest

from wag.figures.tables import kidnap_cost_frame, kidnap_frame
from wag.filter.steps import RECOVERED_STEPS, kidnap_metrics
from wag.world.kidnap import kidnapped
from wag.world.world import world_for


@pytest.fixture(scope="module")
def world():
    return world_for("chicago", 0)


def test_kidnapped_drive_jumps_and_the_odometry_is_not_told(world):
    route = world.route("C-2")
    k = kidnapped(world, route, 60, 2000.0, 5000.0)
    xy, rep = k.route.xy, k.reported_xy
    assert xy.shape == route.xy.shape == rep.shape
    np.testing.assert_array_equal(xy[:60], route.xy[:60])
    jump = float(np.hypot(*(xy[60] - route.xy[60])))
    assert 2000.0 <= jump <= 5000.0 and jump == pytest.approx(k.jump_m)
    # the odometry integrates the drive it believes in: the route's own step into step 60,
    # the new drive's steps after it
    np.testing.assert_allclose(np.diff(rep, axis=0)[59], route.xy[60] - route.xy[59], atol=1e-9)
    np.testing.assert_allclose(np.diff(rep, axis=0)[60:], np.diff(xy, axis=0)[60:], atol=1e-9)
    np.testing.assert_array_equal(rep[:60], xy[:60])
    # the new drive keeps the spacing along the streets (a chord is shorter across a turn)
    steps = np.hypot(*np.diff(xy[60:], axis=0).T)
    assert steps.max() <= route.spacing_m * (1 + 1e-9)
    assert np.median(steps) == pytest.approx(route.spacing_m, rel=1e-9)
    x0, y0, x1, y1 = world.grid.bounds
    assert ((xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1)).all()
    again = kidnapped(world, route, 60, 2000.0, 5000.0)  # seeded by world and route
    np.testing.assert_array_equal(again.route.xy, xy)
    assert k.route.name == "C-2-kidnap60"
    with pytest.raises(ValueError, match="kidnap step"):
        kidnapped(world, route, len(route.xy), 2000.0, 5000.0)


def test_kidnap_metrics_against_a_hand_count():
    err = np.array([900, 50, 20, 10, 3000, 2500, 40, 900, 30, 20, 10, 50, 5.0])
    lost = np.linspace(0, 1, len(err))
    steps = pd.DataFrame({"error_m": err, "lost": lost, "injected": np.arange(len(err))})
    m = kidnap_metrics(steps, 4, 60.0)
    # back: the first step from 4 on with RECOVERED_STEPS (3) in a row within 60 m is 8
    assert RECOVERED_STEPS == 3
    assert m["recovery_steps"] == 4 and m["recovered"] is True
    assert m["error_before_kidnap_m"] == 10 and m["error_at_kidnap_m"] == 3000
    assert m["max_lost_after_kidnap"] == 1.0 and m["injected_total"] == int(np.arange(13).sum())
    never = kidnap_metrics(pd.DataFrame({"error_m": [10.0, 10, 3000, 3000]}), 2, 60.0)
    assert never["recovery_steps"] is None and never["recovered"] is False
    # the run's end counts as back if the last steps are within (fewer than 3 left)
    end = kidnap_metrics(pd.DataFrame({"error_m": [10.0, 10, 3000, 3000, 20]}), 2, 60.0)
    assert end["recovery_steps"] == 2


def test_tables_count_the_runs():
    runs = pd.DataFrame(
        {
            "experiment": ["chicago-c2-kidnap"] * 4,
            "system": ["wag-recover", "wag-recover", "wag", "wag"],
            "recovery_steps": [10, 30, None, None],
            "error_at_kidnap_m": [3000.0, 4000.0, 3000.0, 4000.0],
            "final_error_m": [10.0, 20.0, 3000.0, 4000.0],
            "injected_total": [100, 300, None, None],
        }
    )
    t = kidnap_frame(runs, 25)
    rec = t[t["system"] == "WAG with recovery"].iloc[0]
    assert rec["back within 25 steps"] == "1/2" and rec["recovery steps"] == "20 [10-30]"
    assert rec["final error (m)"] == "15.0" and rec["particles injected"] == "200"
    assert t[t["system"] == "WAG (no recovery)"].iloc[0]["recovery steps"] == "-"
    cost = pd.DataFrame(
        {
            "experiment": ["chicago-c1"] * 4,
            "system": ["wag", "wag", "wag-recover", "wag-recover"],
            "final_error_m": [10.0, 30.0, 11.0, 33.0],
            "convergence_step": [70, 80, 71, 83],
            "converged": [True, True, True, True],
        }
    )
    c = kidnap_cost_frame(cost).iloc[0]
    assert c["change"] == "+10.0 %" and c["change (steps)"] == "+2"


def test_quick_kidnap_group_end_to_end(tmp_path):
    """``wag figures --only kidnap --quick``: the runs (synthetic similarity), whose kidnap
    metrics the per-step tables reproduce, the figure and both tables."""
    from wag.cli.figures_groups import build_kidnap
    from wag.studies import kidnap

    paths = build_kidnap(tmp_path / "out", True, tmp_path / "runs")
    names = {p.name for p in paths}
    assert {"fig_kidnap.png", "table_kidnap.md", "table_kidnap_cost.md"} <= names
    runs = sorted((tmp_path / "runs" / "chicago-c2-kidnap").glob("*-seed0.json"))
    assert {p.name.split("-seed")[0] for p in runs} == {"wag", "wag-recover"}
    step = kidnap.QUICK_KIDNAP["kidnap"]["step"]
    for p in runs:
        s = json.loads(p.read_text())
        steps = pd.read_parquet(p.with_suffix(".parquet"))
        err = steps["error_m"].to_numpy()
        back = next(
            (t - step for t in range(step, len(err)) if (err[t : t + 3] <= 60.0).all()), None
        )
        assert s["metrics"]["recovery_steps"] == back
        assert s["provenance"]["kidnap"]["step"] == step
        truth = steps[["truth_x", "truth_y"]].to_numpy()
        odo = steps[["odometry_x", "odometry_y"]].to_numpy()
        jump = np.hypot(*(truth[step] - truth[step - 1]))
        assert jump > 1500 and np.hypot(*odo[step]) < 500  # the odometry was not told
        if s["system"] == "wag-recover":
            assert "lost" in steps and steps["lost"].between(0, 1).all()
        else:
            assert "lost" not in steps
