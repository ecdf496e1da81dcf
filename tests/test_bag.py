"""ROS 2 bags in and out end to end: ``wag world export-drive --format mcap|sqlite3`` against the
folder drive of the same route and seed (images bit for bit, the odometry and its noise to the
interpolation's closed form), ``wag localize BAG`` against ``wag localize FOLDER``, and the
estimates' MCAP read back with rosbags.

The world is the synthetic Singapore (256 tiles), the network has random weights, 6 steps and
2,000 particles (as tests/test_localize_drive.py); a camera (fov90) bag of 3 steps of Chicago's
C-1 for the body-frame odometry.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from localize_env import random_singapore

from wag.cli import main
from wag.localizer import read_drive
from wag.localizer.bag import interpolate_pose, load_bag, read_bag
from wag.localizer.bag_export import START_S
from wag.localizer.bag_out import DIAGNOSTIC_KEYS, partial_folder
from wag.localizer.panorama import read_image
from wag.localizer.run import drive_paths

pytestmark = pytest.mark.slow

N_STEPS = 6
SETTINGS = ["--set", "n_particles=2000", "--set", "system.measurement.beta=2.0"]
NS = 1_000_000_000


def _quiet(m: str) -> None:
    pass


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    root = tmp_path_factory.mktemp("bag")
    formats = (("drive", "folder"), ("mcap", "mcap"), ("sqlite3", "sqlite3"))
    exports = [(name, ["--format", fmt]) for name, fmt in formats]
    ckpt, tiles, mp = random_singapore(root, N_STEPS, exports)
    yield root, ckpt, tiles
    mp.undo()


def localize(root: Path, tiles: Path, drive: str, out: str, *extra: str) -> int:
    argv = ["localize", str(root / drive), "--tiles", str(tiles), "--out", str(root / out)]
    argv += ["--threads", str(torch.get_num_threads())]
    return main([*argv, "--quiet", *SETTINGS, *extra])


def corner_offsets(t_img: np.ndarray, t_odo: np.ndarray) -> np.ndarray:
    """``(T,)`` ``a b / (a + b)`` of each image: ``a``, ``b`` seconds from the odometry samples
    before and after it (0 on a sample). Linear interpolation between those two samples of a
    path that is linear in time on either side of the image, with velocities ``v`` before and
    ``w`` after, lands at ``p + (a b / (a + b)) (w - v)``: the corner cut."""
    lo = t_odo[np.searchsorted(t_odo, t_img, side="right") - 1]
    hi = t_odo[np.searchsorted(t_odo, t_img, side="left")]
    a, b = t_img - lo, hi - t_img
    return np.where((a > 0) & (b > 0), a * b / np.where(a + b > 0, a + b, 1.0), 0.0)


def continued_rates(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``(T + 1, ...)`` the rate of change of ``values`` ``(T, ...)`` in each segment, the first
    and last continued beyond the ends (as the bag's odometry is)."""
    r = np.diff(values, axis=0) / np.diff(t).reshape(-1, *([1] * (values.ndim - 1)))
    return np.concatenate([r[:1], r, r[-1:]])


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_the_bag_holds_the_folder_drive_to_the_interpolation(env, storage):
    """Images: the folder's PNG files byte for byte. Truth: exact (it is recorded at the image
    stamps). Odometry: the bag's poses lie on the piecewise-linear path through the folder's
    (summed) odometry, sampled at jittered stamps, so the pose read at an image is off by exactly
    the corner cut ``c_t (w_t - v_t)`` (:func:`corner_offsets`), at most ``gap_t / 4 |w_t -
    v_t|``; the moves by the difference of two of those. The noise: the cumulative variance is
    piecewise linear too, so ``sigma_t^2`` is the configured ``(noise_frac |u_t|)^2`` plus the
    same corner terms of the variance's rates."""
    root, _, _ = env
    folder = read_drive(root / "drive")
    rec = load_bag(root / storage, warn=_quiet, say=_quiet)
    bag = rec.drive()
    assert rec.image_topic == "/camera/image/compressed" and rec.truth.topic == "/ground_truth"
    assert len(bag) == N_STEPS and bag.meta["prior"] == folder.meta["prior"]
    assert {k: bag.meta[k] for k in ("experiment", "seed")} == {
        "experiment": "singapore",
        "seed": 0,
    }
    for t in range(N_STEPS):
        assert bag.images[t].load() == folder.images[t].read_bytes()
        np.testing.assert_array_equal(read_image(bag.images[t]), read_image(folder.images[t]))
    np.testing.assert_array_equal(bag.stamps_ns, START_S * NS + NS * np.arange(N_STEPS))
    np.testing.assert_array_equal(bag.truth_xy, folder.truth_xy)
    t_img, t_odo = bag.stamps_ns / 1e9, rec.odometry.stamps_s
    c = corner_offsets(t_img, t_odo)
    assert np.all(c > 0)  # no image on an odometry stamp: the corners are there to see
    pos = np.vstack([[0.0, 0.0], np.cumsum(folder.odometry_xy, axis=0)])
    kink = np.diff(continued_rates(pos, t_img), axis=0)  # (T, 2) w_t - v_t
    want = np.diff(pos + c[:, None] * kink, axis=0)
    err = np.abs(bag.odometry_xy - folder.odometry_xy)
    np.testing.assert_allclose(bag.odometry_xy, want, atol=1e-4)
    gap = np.array([np.diff(t_odo[(t_odo >= s - 0.5) & (t_odo <= s + 0.5)]).max() for s in t_img])
    bound = gap / 4 * np.hypot(*kink.T)
    assert np.all(np.hypot(*err.T) <= bound[:-1] + bound[1:] + 1e-4), (err, bound)
    noise = folder.meta["odometry_noise_frac"]
    var = np.r_[0.0, np.cumsum((noise * folder.step_m) ** 2)]
    var_hat = var + c * np.diff(continued_rates(var, t_img))
    np.testing.assert_allclose(bag.odometry_sigma_m**2, np.diff(var_hat), atol=1e-6)
    np.testing.assert_allclose(bag.odometry_sigma_m, noise * folder.step_m, rtol=0.05)


def test_a_bag_localises_as_the_folder_drive_to_the_interpolation(env):
    """The bag's steps differ from the folder's by the interpolation (the test above): each
    particle moves by the odometry plus ``sigma z`` with the same draws ``z`` (the same seeds),
    so twin particles of the two runs stay within ``D_t = sum_u (|delta_u| + 4.5 |sigma'_u -
    sigma_u|)`` of each other (``delta`` the odometry's difference; 4.5 bounds ``|z|`` of 2,000
    normal draws but for a 1e-5 chance), and so do the weighted means while the weights agree.
    They change only for twins on either side of a tile boundary, at most the fraction ``4 D /
    tile_m`` of a cloud (two boundaries an axis), and reweighting or resampling that mass moves
    the mean by at most the cloud's width (3 spreads): the tolerance is ``D_t + sum_u 12 D_u
    spread_u / tile_m``. (Measured: 0.35 m at most, within ``D_t`` alone.) The same bag in both
    storages gives the same numbers bit for bit."""
    from wag.tiles.database import load_tile_database

    root, _, tiles = env
    for name in ("drive", "mcap", "sqlite3"):
        assert localize(root, tiles, name, f"out-{name}") == 0
    a = pd.read_parquet(drive_paths(root / "out-drive", "wag", 0)["table"])
    b = pd.read_parquet(drive_paths(root / "out-mcap", "wag", 0)["table"])
    c = pd.read_parquet(drive_paths(root / "out-sqlite3", "wag", 0)["table"])
    cols = ["estimate_x", "estimate_y", "spread_m", "ess", "error_m"]
    pd.testing.assert_frame_equal(b[cols], c[cols], check_exact=True)
    folder, bag = read_drive(root / "drive"), read_bag(root / "mcap", warn=_quiet, say=_quiet)
    delta = np.hypot(*(bag.odometry_xy - folder.odometry_xy).T)
    dsig = np.abs(bag.odometry_sigma_m - folder.meta["odometry_noise_frac"] * folder.step_m)
    d = np.r_[0.0, np.cumsum(delta + 4.5 * dsig)]
    tile_m = load_tile_database(tiles).grid.tile_m
    tol = d + np.cumsum(12.0 * d * a["spread_m"].to_numpy() / tile_m)
    off = np.hypot(a["estimate_x"] - b["estimate_x"], a["estimate_y"] - b["estimate_y"])
    assert np.all(off <= tol + 1e-9), (off.tolist(), tol.tolist())
    s = json.loads(drive_paths(root / "out-mcap", "wag", 0)["summary"].read_text())
    assert s["drive_meta"]["bag"]["odometry_topic"] == "/odom" and s["frames_dropped"] == 0
    assert s["prior"].startswith("exact:") and "average_error_m" in s["metrics"]


def _read_mcap(path: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([path]) as r:
        for conn, t, raw in r.messages():
            out.setdefault(conn.topic, []).append((t, r.deserialize(raw, conn.msgtype)))
    return out


def test_the_estimates_mcap_holds_pose_fix_and_diagnostics_at_the_image_stamps(env):
    from wag.tiles.database import load_tile_database

    root, _, tiles = env
    paths = drive_paths(root / "out-mcap", "wag", 0)
    if not paths["table"].exists():
        assert localize(root, tiles, "mcap", "out-mcap") == 0
    assert paths["mcap"].is_file() and not partial_folder(paths["mcap"]).exists()
    table = pd.read_parquet(paths["table"])
    msgs = _read_mcap(paths["mcap"])
    assert {k: len(v) for k, v in msgs.items()} == {
        "/wag/pose": N_STEPS,
        "/wag/fix": N_STEPS,
        "/wag/diagnostics": N_STEPS,
    }
    stamps = START_S * NS + NS * np.arange(N_STEPS)
    frame = load_tile_database(tiles).frame
    for k in range(N_STEPS):
        (tp, pose), (tf, fix), (td, diag) = (msgs[n][k] for n in msgs)
        for tt, m in ((tp, pose), (tf, fix), (td, diag)):
            assert tt == stamps[k] and m.header.stamp.sec * NS + m.header.stamp.nanosec == tt
        p = pose.pose.pose.position
        assert (p.x, p.y) == pytest.approx((table["estimate_x"][k], table["estimate_y"][k]))
        cov = pose.pose.covariance
        assert math.sqrt(cov[0] + cov[7]) == pytest.approx(table["spread_m"][k], rel=1e-6)
        assert cov[1] == cov[6] and pose.header.frame_id == "map"
        lat, lon = frame.latlon_of_xy(np.array([[p.x, p.y]]))[0]
        assert (fix.latitude, fix.longitude) == (lat, lon)
        assert list(fix.position_covariance[[0, 1, 3, 4]]) == [cov[0], cov[1], cov[6], cov[7]]
        values = {kv.key: kv.value for kv in diag.status[0].values}
        assert tuple(values) == DIAGNOSTIC_KEYS
        assert float(values["spread_m"]) == pytest.approx(table["spread_m"][k], rel=1e-5)
        assert float(values["ess"]) == pytest.approx(table["ess"][k], rel=1e-5)
        converged = values["converged"] == "true"
        assert fix.status.status == (0 if converged else -1)
        assert float(values["mass_within_tile"]) >= (0.9 if converged else 0.0)
    # a folder drive's estimates are stamped one second a step
    paths = drive_paths(root / "out-drive", "wag", 0)
    if not paths["table"].exists():
        assert localize(root, tiles, "drive", "out-drive") == 0
    times = [t for t, _ in _read_mcap(paths["mcap"])["/wag/pose"]]
    assert times == [NS * k for k in range(N_STEPS)]


def test_no_mcap_and_list(env, capsys):
    root, _, tiles = env
    assert localize(root, tiles, "mcap", "out-nomcap", "--no-mcap") == 0
    paths = drive_paths(root / "out-nomcap", "wag", 0)
    assert paths["table"].exists() and not paths["mcap"].exists()
    assert main(["localize", "--list", str(root / "sqlite3")]) == 0
    out = capsys.readouterr().out
    for topic in ("/camera/image/compressed", "/odom", "/ground_truth", "/wag/drive"):
        assert topic in out
    assert "1.00 Hz" in out and " 9." in out  # the odometry at about 10 Hz (jittered, drops)


def test_a_camera_bag_holds_the_views_and_reads_as_body_frame_odometry(tmp_path, monkeypatch):
    """``--camera fov90 --format mcap``: the views bit for bit, the true headings to rounding,
    and the body-frame moves to the interpolation: at exact poses (odometry stamps on the
    images) they would be the folder's rows exactly (test_bag_errors' circle), here off by the
    corner cuts of the position and the yaw (:func:`corner_offsets`), which the rows recomputed
    from the folder's poses shifted by them match."""
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    for name, fmt in (("f", "folder"), ("b", "mcap")):
        argv = ["world", "export-drive", "C-1", str(tmp_path / name), "--camera", "fov90"]
        assert main([*argv, "--steps", "3", "--seed", "2", "-q", "--format", fmt]) == 0
    folder = read_drive(tmp_path / "f")
    rec = load_bag(tmp_path / "b", warn=_quiet, say=_quiet)
    bag = rec.drive(body=True)
    assert bag.camera == folder.camera and bag.odometry_xy is None
    for t in range(3):
        np.testing.assert_array_equal(read_image(bag.images[t]), read_image(folder.images[t]))
    np.testing.assert_allclose(bag.true_heading_deg, folder.true_heading_deg, atol=1e-9)
    np.testing.assert_array_equal(bag.truth_xy, folder.truth_xy)
    # the folder's poses (composed from the true first heading), shifted by the corner cuts
    from wag.localizer.bag import body_moves
    from wag.localizer.bag_export import image_poses

    xy, yaw = image_poses(folder)
    t_img = bag.stamps_ns / 1e9
    c = corner_offsets(t_img, rec.odometry.stamps_s)
    xy_hat = xy + c[:, None] * np.diff(continued_rates(xy, t_img), axis=0)
    turn = np.unwrap(yaw)
    yaw_hat = turn + c * np.diff(continued_rates(turn, t_img))
    np.testing.assert_allclose(bag.odometry_body, body_moves(xy_hat, yaw_hat), atol=1e-4)
    np.testing.assert_allclose(body_moves(xy, yaw), folder.odometry_body, atol=1e-9)
    pos, ang = interpolate_pose(t_img, xy, yaw, t_img)  # exact at its own samples
    np.testing.assert_array_equal(pos, xy)
