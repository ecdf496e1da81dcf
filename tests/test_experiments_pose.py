"""The run stage over pose (issue 28): a camera experiment's systems on a small synthetic
scenario whose database has one vector per (tile, heading bin), checked against the scenario's
truth and an independent recomputation of the odometry."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from pose_runs import N_STEPS, K, pose_inputs, pose_route
from synthetic_runs import GRID

from wag.config import ConfigError
from wag.experiments import make_config, run_experiment
from wag.experiments.loop import HEADING_COLUMNS, map_frame_odometry


@pytest.fixture
def checkpoint(tmp_path):
    path = tmp_path / "pose.pt"
    path.write_bytes(b"not read: the synthetic inputs replace the network")
    return str(path)


def _conf(system: str, checkpoint: str, **over) -> dict:
    base = {
        "n_particles": 20_000,  # 4,608 (tile, bin) cells: 4,000 particles lock on a wrong one
        "init": {"sigma_m": 300.0, "offset_m": 150.0},
        "system": {"checkpoint": checkpoint},
    }
    return make_config("chicago-c1-fov90", system, {**base, **over})


def _run(conf: dict, seed: int, runs_dir) -> dict:
    path = run_experiment(
        conf,
        seed,
        runs_dir,
        rerun=False,
        progress=False,
        prepare=pose_inputs,
        fingerprint={"world_version": "synthetic-test"},
    )
    return json.loads(path.read_text())


def test_camera_experiments_carry_the_camera_and_pose_systems(checkpoint) -> None:
    c = _conf("rewag", checkpoint)
    assert c["camera"] == {"name": "fov90", "mount_yaw_deg": 0.0, "yaw_noise_deg": 1.0}
    assert c["system"]["filter"] == "pose" and c["system"]["heading"]["prior"] == "uniform"
    assert make_config("chicago-c1-fov72", "wag")["camera"]["name"] == "fov72"
    assert make_config("chicago-c1-fov90", "fov-agnostic")["system"]["ground_view"] == "camera"
    # the paper's experiments keep their configurations (and their runs' hashes)
    assert "camera" not in make_config("chicago-c1", "wag")
    with pytest.raises(ConfigError, match="pose filter needs a camera experiment"):
        make_config("chicago-c1", "rewag", {"system": {"checkpoint": checkpoint}})
    with pytest.raises(ConfigError, match="camera.name"):
        _conf("rewag", checkpoint, camera={"name": "fisheye"})


def test_map_frame_odometry_turns_body_rows_by_the_heading() -> None:
    odo = np.array([[10.0, 0.0, 5.0], [0.0, 2.0, 0.0], [3.0, -1.0, 0.0]])
    got = map_frame_odometry(odo, np.array([90.0, 0.0, 180.0, 0.0]))
    # east-facing forward is +x; north-facing left is -x (west); south-facing: forward -y,
    # left (east) +x, right (west) -x
    np.testing.assert_allclose(got, [[10.0, 0.0], [-2.0, 0.0], [-1.0, -3.0]], atol=1e-12)


def test_a_pose_run_finds_position_and_heading(tmp_path, checkpoint) -> None:
    s = _run(_conf("rewag", checkpoint), 0, tmp_path)
    steps = pd.read_parquet(tmp_path / "chicago-c1-fov90" / "rewag-seed0.parquet")
    assert set(HEADING_COLUMNS) <= set(steps.columns)
    xy, heading = pose_route()
    np.testing.assert_allclose(steps["truth_heading_deg"], heading, atol=1e-4)
    m = s["metrics"]
    assert m["converged"] and m["final_error_m"] < 60.0
    assert m["final_heading_error_deg"] < 360.0 / K  # within a bin
    # the heading error column is |wrap(estimate - truth)|, recomputed here
    d = np.abs((steps["estimate_heading_deg"] - steps["truth_heading_deg"] + 180.0) % 360 - 180)
    np.testing.assert_allclose(steps["heading_error_deg"], d, atol=1e-3)
    # the table's odometry is the noisy body-frame odometry in the map frame: within the noise
    # (2 % of 100 m per axis, 1 degree of yaw) of the true displacement
    true = np.diff(xy, axis=0)
    got = steps[["odometry_x", "odometry_y"]].to_numpy()[1:]
    assert np.median(np.hypot(*(got - true).T)) < 6.0
    assert s["init"]["heading"] == {"kind": "uniform"}
    # the true (tile, bin) cell's similarity and rank, recomputed by brute force
    inp = pose_inputs(None)
    sims = np.stack([inp.tiles.similarity(q).copy() for q in inp.queries])
    cell = GRID.index_of_xy(xy) * K + np.floor(heading * K / 360.0 + 0.5).astype(int) % K
    true_s = sims[np.arange(N_STEPS), cell]
    np.testing.assert_allclose(steps["true_similarity"], true_s, rtol=1e-6)
    ranks = [int(np.sum(sims[t] > true_s[t])) for t in range(N_STEPS)]
    assert steps["true_rank"].tolist() == ranks


def test_compass_prior_starts_near_the_true_heading(tmp_path, checkpoint) -> None:
    s = _run(_conf("rewag-compass", checkpoint), 1, tmp_path)
    init = s["init"]["heading"]
    assert init["kind"] == "compass" and init["sigma_deg"] == 10.0
    err = abs((init["mean_deg"] - pose_route()[1][0] + 180.0) % 360.0 - 180.0)
    assert err < 40.0  # a reading within 4 sigma
    steps = pd.read_parquet(tmp_path / "chicago-c1-fov90" / "rewag-compass-seed1.parquet")
    # from the compass the heading is known from the first step: spread about sigma, not 360
    assert steps["heading_spread_deg"].iloc[0] < 20.0


def test_a_pose_filter_without_headings_refuses_to_run(tmp_path, checkpoint) -> None:
    def no_heading(conf):
        inp = pose_inputs(conf)
        inp.truth_heading_deg = None
        return inp

    with pytest.raises((ValueError, TypeError)):
        run_experiment(
            _conf("rewag", checkpoint),
            0,
            tmp_path,
            rerun=False,
            progress=False,
            prepare=no_heading,
            fingerprint={"world_version": "synthetic-test"},
        )
